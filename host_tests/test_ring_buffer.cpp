// SpscRing: ordering, overflow (drop newest, count, report), wrap-around, and a two-thread stress
// test that must run clean under ThreadSanitizer (preset host-tsan).
#include <gtest/gtest.h>

#include <atomic>
#include <cstdint>
#include <random>
#include <thread>
#include <vector>

#include "elbowcal/firmware/spsc_ring.hpp"
#include "elbowcal/types.hpp"

namespace {

using elbowcal::firmware::SpscRing;

TEST(RingBuffer, EmptyPopFails) {
  SpscRing<int, 4> ring;
  int v = -1;
  EXPECT_FALSE(ring.pop(v));
  EXPECT_EQ(v, -1);
  EXPECT_EQ(ring.size_approx(), 0u);
  EXPECT_EQ(ring.take_dropped(), 0u);
}

TEST(RingBuffer, FifoOrderAcrossManyWraps) {
  SpscRing<uint32_t, 8> ring;
  uint32_t next_in = 0;
  uint32_t next_out = 0;
  std::mt19937 rng(7);
  for (int round = 0; round < 2000; ++round) {
    const int n_push = static_cast<int>(rng() % 9);  // 0..8, never more than the capacity here
    for (int i = 0; i < n_push && ring.size_approx() < ring.capacity(); ++i) ASSERT_TRUE(ring.push(next_in++));
    const int n_pop = static_cast<int>(rng() % 9);
    for (int i = 0; i < n_pop; ++i) {
      uint32_t v = 0;
      if (!ring.pop(v)) break;
      ASSERT_EQ(v, next_out++);
    }
  }
  uint32_t v = 0;
  while (ring.pop(v)) ASSERT_EQ(v, next_out++);
  EXPECT_EQ(next_in, next_out);
  EXPECT_GT(next_in, 1000u);  // the indices wrapped the 8 slots many times
  EXPECT_EQ(ring.take_dropped(), 0u);
}

TEST(RingBuffer, OverflowDropsNewestAndCounts) {
  SpscRing<int, 4> ring;
  for (int i = 0; i < 4; ++i) EXPECT_TRUE(ring.push(i));
  EXPECT_EQ(ring.size_approx(), 4u);
  EXPECT_FALSE(ring.push(100));
  EXPECT_FALSE(ring.push(101));
  EXPECT_FALSE(ring.push(102));
  EXPECT_EQ(ring.dropped_total_producer(), 3u);
  EXPECT_EQ(ring.take_dropped(), 3u);
  EXPECT_EQ(ring.take_dropped(), 0u);  // reported once
  // The stored elements are the oldest four, in order.
  for (int i = 0; i < 4; ++i) {
    int v = -1;
    ASSERT_TRUE(ring.pop(v));
    EXPECT_EQ(v, i);
  }
  // Space again: pushes succeed, the next drop is counted afresh.
  for (int i = 0; i < 4; ++i) EXPECT_TRUE(ring.push(10 + i));
  EXPECT_FALSE(ring.push(99));
  EXPECT_EQ(ring.take_dropped(), 1u);
  int v = -1;
  ASSERT_TRUE(ring.pop(v));
  EXPECT_EQ(v, 10);
}

TEST(RingBuffer, HoldsStructsWithEigenMembers) {
  struct Sample {
    int64_t t_ns = 0;
    elbowcal::ImuSample imu;
  };
  SpscRing<Sample, 16> ring;
  Sample s;
  s.t_ns = 42;
  s.imu.gyr_rad_s = elbowcal::Vec3(1.0, -2.0, 0.25);
  s.imu.has_mag = true;
  ASSERT_TRUE(ring.push(s));
  Sample out;
  ASSERT_TRUE(ring.pop(out));
  EXPECT_EQ(out.t_ns, 42);
  EXPECT_EQ(out.imu.gyr_rad_s, elbowcal::Vec3(1.0, -2.0, 0.25));
  EXPECT_TRUE(out.imu.has_mag);
}

// One producer, one consumer, a small ring so it fills constantly. Every element carries a sequence
// number and a checksum of its payload: the consumer checks that what it receives is strictly
// increasing (order kept, no duplicates), intact (no torn slot), and that received + dropped equals
// sent. Run under TSan this also proves the acquire/release pairs are enough.
struct StressItem {
  uint64_t seq = 0;
  uint64_t payload[7] = {};
  uint64_t checksum = 0;
};

void run_stress(uint32_t seed, uint64_t n_items) {
  SpscRing<StressItem, 64> ring;
  std::atomic<bool> producer_done{false};
  std::thread producer([&] {
    std::mt19937_64 rng(seed);
    for (uint64_t i = 0; i < n_items; ++i) {
      StressItem it;
      it.seq = i;
      uint64_t sum = i;
      for (auto& p : it.payload) {
        p = rng();
        sum ^= p;
      }
      it.checksum = sum;
      ring.push(it);  // never blocks; may drop
      if ((rng() & 1023u) == 0) std::this_thread::yield();
    }
    producer_done.store(true, std::memory_order_release);
  });
  uint64_t received = 0;
  uint64_t last_seq = 0;
  bool any = false;
  std::mt19937 rng(seed + 1);
  auto check = [&](const StressItem& it) {
    uint64_t sum = it.seq;
    for (auto p : it.payload) sum ^= p;
    EXPECT_EQ(sum, it.checksum) << "torn slot at seq " << it.seq;
    if (any) {
      EXPECT_GT(it.seq, last_seq) << "order broken";
    }
    last_seq = it.seq;
    any = true;
    ++received;
  };
  uint64_t dropped = 0;
  StressItem it;
  while (!producer_done.load(std::memory_order_acquire)) {
    if (ring.pop(it)) {
      check(it);
      if ((rng() & 255u) == 0) std::this_thread::yield();  // let the ring fill up now and then
    } else {
      dropped += ring.take_dropped();
    }
  }
  while (ring.pop(it)) check(it);  // the producer has finished: drain what is left
  producer.join();
  dropped += ring.take_dropped();
  EXPECT_EQ(received + dropped, n_items);
  EXPECT_GT(received, 0u);
  EXPECT_EQ(dropped, ring.dropped_total_producer());
}

TEST(RingBuffer, TwoThreadStress) {
  for (uint32_t seed : {1u, 2u, 3u}) run_stress(seed, 200000);
}

}  // namespace
