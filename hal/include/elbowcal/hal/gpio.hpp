// Narrow GPIO, clock and timer interfaces. Linux implementations: libgpiod and timerfd (hal/src).
#pragma once

#include <cstdint>

namespace elbowcal::hal {

/// A data-ready or button line that delivers edges with the kernel's timestamp.
class EdgeEventSource {
 public:
  virtual ~EdgeEventSource() = default;
  enum class Wait : uint8_t { event, timeout, error };
  /// Wait up to timeout_ns for a rising edge; on Wait::event, timestamp_ns is the kernel's
  /// CLOCK_MONOTONIC timestamp of the edge (taken in hard-IRQ context), not the wake-up time.
  virtual Wait wait_edge(int64_t timeout_ns, int64_t& timestamp_ns) = 0;
  /// Current level of the line (true = high).
  virtual bool level() = 0;
};

class DigitalOutput {
 public:
  virtual ~DigitalOutput() = default;
  virtual bool set(bool on) = 0;  ///< false on failure
};

class MonotonicClock {
 public:
  virtual ~MonotonicClock() = default;
  virtual int64_t now_ns() const = 0;  ///< CLOCK_MONOTONIC [ns]
};

/// Absolute periodic timer. wait() returns the number of expirations since the last call (1 when on
/// time; above 1 means missed ticks), or 0 on error.
class PeriodicTimer {
 public:
  virtual ~PeriodicTimer() = default;
  virtual uint64_t wait() = 0;
};

}  // namespace elbowcal::hal
