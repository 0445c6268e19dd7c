// Lock-free single-producer single-consumer ring buffer with a compile-time, power-of-two capacity
// (ETL / Rigtorp style). It connects exactly two threads: the producer (e.g. the acquisition thread)
// and the consumer (e.g. the 100 Hz tick). Neither side ever blocks, locks or allocates.
//
// Overflow policy: push() on a full ring drops the NEW element and counts the drop; the consumer
// learns about drops through take_dropped(). Dropping the newest keeps the consumer's view in order
// and means the producer never has to touch the consumer's index.
//
// Memory ordering: the producer publishes an element by storing head_ with release after writing
// the slot; the consumer acquires head_ before reading the slot, and releases tail_ after it has
// copied the slot out, so the producer (acquiring tail_) never overwrites a slot still being read.
// Indices are free-running unsigned counters (modular arithmetic; the capacity divides 2^N, so the
// difference head - tail stays correct across wrap-around, also with a 32-bit size_t on armhf).
#pragma once

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <new>
#include <type_traits>

namespace elbowcal::firmware {

/// Cache-line size used to keep the two threads' indices apart (no false sharing). 64 bytes is right
/// for the Cortex-A53 of the Pi Zero 2 W and for x86; a constant so the layout is the same everywhere.
inline constexpr std::size_t kCacheLine = 64;

template <typename T, std::size_t kCapacity>
class SpscRing {
  static_assert(kCapacity >= 2, "capacity must be at least 2");
  static_assert((kCapacity & (kCapacity - 1)) == 0, "capacity must be a power of two");
  // Elements are copied in and out. Eigen's fixed-size types do not declare their copy noexcept but
  // cannot throw (no allocation), so only copyability is required here.
  static_assert(std::is_copy_assignable_v<T>, "elements are copied in and out");
  static_assert(std::is_default_constructible_v<T>, "slots are default-constructed once, up front");
  static_assert(std::atomic<std::size_t>::is_always_lock_free, "index atomics must be lock-free");
  static_assert(std::atomic<std::uint64_t>::is_always_lock_free, "drop counter must be lock-free");

 public:
  static constexpr std::size_t capacity() { return kCapacity; }

  SpscRing() = default;
  SpscRing(const SpscRing&) = delete;
  SpscRing& operator=(const SpscRing&) = delete;

  // ---- producer thread only -------------------------------------------------------------------

  /// Appends a copy of value. Never blocks. On a full ring the value is dropped, the drop counted,
  /// and false returned.
  bool push(const T& value) noexcept {
    const std::size_t head = head_.load(std::memory_order_relaxed);  // only we write head_
    if (head - tail_cache_ == kCapacity) {
      tail_cache_ = tail_.load(std::memory_order_acquire);  // see what the consumer has freed
      if (head - tail_cache_ == kCapacity) {
        // Only the producer writes dropped_; relaxed load + release store is enough and is a plain
        // store on every target (no read-modify-write needed).
        dropped_.store(dropped_.load(std::memory_order_relaxed) + 1, std::memory_order_release);
        return false;
      }
    }
    slots_[head & kMask] = value;
    head_.store(head + 1, std::memory_order_release);  // publish the slot
    return true;
  }

  /// Total drops since construction, as seen by the producer.
  std::uint64_t dropped_total_producer() const noexcept { return dropped_.load(std::memory_order_relaxed); }

  // ---- consumer thread only -------------------------------------------------------------------

  /// Copies the oldest element into out and removes it; false when empty. Never blocks.
  bool pop(T& out) noexcept {
    const std::size_t tail = tail_.load(std::memory_order_relaxed);  // only we write tail_
    if (tail == head_cache_) {
      head_cache_ = head_.load(std::memory_order_acquire);  // see what the producer published
      if (tail == head_cache_) return false;
    }
    out = slots_[tail & kMask];
    tail_.store(tail + 1, std::memory_order_release);  // hand the slot back to the producer
    return true;
  }

  /// Drops counted since the previous call (consumer thread only: it keeps the last seen total).
  std::uint64_t take_dropped() noexcept {
    const std::uint64_t total = dropped_.load(std::memory_order_acquire);
    const std::uint64_t fresh = total - dropped_reported_;
    dropped_reported_ = total;
    return fresh;
  }

  // ---- either thread (a snapshot, may be stale by the time it is used) ------------------------

  /// Number of elements currently stored.
  std::size_t size_approx() const noexcept {
    const std::size_t tail = tail_.load(std::memory_order_acquire);
    const std::size_t head = head_.load(std::memory_order_acquire);
    return head - tail;
  }

 private:
  static constexpr std::size_t kMask = kCapacity - 1;

  // Producer-owned line: head_ (written by the producer) and its cached copy of tail_.
  alignas(kCacheLine) std::atomic<std::size_t> head_{0};
  std::size_t tail_cache_ = 0;   ///< producer's last view of tail_
  std::atomic<std::uint64_t> dropped_{0};  ///< total drops, written by the producer only

  // Consumer-owned line: tail_ (written by the consumer) and its cached copy of head_.
  alignas(kCacheLine) std::atomic<std::size_t> tail_{0};
  std::size_t head_cache_ = 0;   ///< consumer's last view of head_
  std::uint64_t dropped_reported_ = 0;  ///< consumer's last reported drop total

  alignas(kCacheLine) std::array<T, kCapacity> slots_{};
};

}  // namespace elbowcal::firmware
