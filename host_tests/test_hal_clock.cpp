// Clocks and periodic timers: the timerfd's missed-tick counting on the real CLOCK_MONOTONIC, the
// simulated clocks used by `elbowd --simulate`, and the generic timer over any clock.
#include <gtest/gtest.h>
#include <time.h>

#include <thread>

#include "elbowcal/hal/clock.hpp"

namespace hal = elbowcal::hal;

namespace {

int64_t monotonic_now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

}  // namespace

TEST(HalClock, SystemClockIsClockMonotonic) {
  hal::SystemClock clock;
  const int64_t a = monotonic_now_ns();
  const int64_t b = clock.now_ns();
  const int64_t c = monotonic_now_ns();
  EXPECT_LE(a, b);
  EXPECT_LE(b, c);
}

TEST(HalClock, SystemClockSleepsUntilAnAbsoluteInstant) {
  hal::SystemClock clock;
  const int64_t target = clock.now_ns() + 3'000'000;
  clock.sleep_until_ns(target);
  EXPECT_GE(clock.now_ns(), target);
  // A target in the past returns at once.
  const int64_t before = clock.now_ns();
  clock.sleep_until_ns(before - 1'000'000'000);
  EXPECT_LT(clock.now_ns() - before, 500'000'000);  // generous: the machine may be loaded
}

TEST(HalClock, ManualClockJumpsAndNeverGoesBack) {
  hal::ManualClock clock(1000);
  EXPECT_EQ(clock.now_ns(), 1000);
  clock.sleep_until_ns(5000);
  EXPECT_EQ(clock.now_ns(), 5000);
  clock.sleep_until_ns(2000);  // in the past: no effect
  EXPECT_EQ(clock.now_ns(), 5000);
  clock.advance_ns(250);
  EXPECT_EQ(clock.now_ns(), 5250);
}

TEST(HalClock, ManualClockIsSafeAcrossThreads) {
  hal::ManualClock clock(0);
  std::thread a([&] {
    for (int i = 1; i <= 10000; ++i) clock.sleep_until_ns(2 * i);
  });
  std::thread b([&] {
    for (int i = 1; i <= 10000; ++i) clock.sleep_until_ns(2 * i + 1);
  });
  a.join();
  b.join();
  EXPECT_EQ(clock.now_ns(), 20001);
}

TEST(HalClock, ScaledClockRunsFaster) {
  const double speed = 20.0;
  hal::ScaledClock clock(speed, 1'000'000'000);
  const int64_t real0 = monotonic_now_ns();
  const int64_t sim0 = clock.now_ns();
  EXPECT_GE(sim0, 1'000'000'000);
  // 100 ms of simulated time takes about 5 ms of real time.
  clock.sleep_until_ns(sim0 + 100'000'000);
  const int64_t real_elapsed = monotonic_now_ns() - real0;
  EXPECT_GE(clock.now_ns(), sim0 + 100'000'000);
  EXPECT_GE(real_elapsed, 4'000'000);
  EXPECT_LT(real_elapsed, 500'000'000);  // generous: a loaded CI machine
}

TEST(HalTimer, TimerFdCountsMissedTicks) {
  hal::ErrorText error;
  const int64_t period = 2'000'000;  // 2 ms
  auto timer = hal::TimerFdPeriodicTimer::open(period, monotonic_now_ns() + period, error);
  ASSERT_NE(timer, nullptr) << error.c_str();
  EXPECT_EQ(timer->period_ns(), period);
  EXPECT_GE(timer->wait(), 1u);
  const uint64_t missed_before = timer->missed_ticks();
  // Sleep past five periods: the next read reports them as one wake-up with several expirations.
  std::this_thread::sleep_for(std::chrono::microseconds(11'000));
  const uint64_t expirations = timer->wait();
  EXPECT_GE(expirations, 5u);
  EXPECT_EQ(timer->missed_ticks() - missed_before, expirations - 1);
}

TEST(HalTimer, TimerFdStaysOnItsAbsoluteGrid) {
  hal::ErrorText error;
  const int64_t period = 50'000'000;
  const int64_t first = monotonic_now_ns() + period;
  auto timer = hal::TimerFdPeriodicTimer::open(period, first, error);
  ASSERT_NE(timer, nullptr) << error.c_str();
  uint64_t expirations = 0;
  for (int i = 0; i < 3; ++i) {
    const uint64_t n = timer->wait();
    ASSERT_GE(n, 1u);
    expirations += n;
    // Woken no earlier than the k-th absolute deadline, whatever the latency of the earlier wake-ups.
    EXPECT_GE(monotonic_now_ns(), first + static_cast<int64_t>(expirations - 1) * period);
  }
  EXPECT_EQ(timer->missed_ticks(), expirations - 3);
}

TEST(HalTimer, TimerFdRejectsNonPositivePeriod) {
  hal::ErrorText error;
  EXPECT_EQ(hal::TimerFdPeriodicTimer::open(0, 0, error), nullptr);
  EXPECT_NE(std::string(error.c_str()).find("period 0 ns must be positive"), std::string::npos) << error.c_str();
}

TEST(HalTimer, ClockTimerCountsMissedTicksOnAManualClock) {
  hal::ManualClock clock(0);
  hal::ClockPeriodicTimer timer(clock, 10'000'000, 10'000'000);
  EXPECT_EQ(timer.wait(), 1u);
  EXPECT_EQ(clock.now_ns(), 10'000'000);
  EXPECT_EQ(timer.wait(), 1u);
  EXPECT_EQ(clock.now_ns(), 20'000'000);
  clock.advance_ns(35'000'000);  // now 55 ms: deadlines 30, 40, 50 passed
  EXPECT_EQ(timer.wait(), 3u);
  EXPECT_EQ(timer.missed_ticks(), 2u);
  EXPECT_EQ(timer.wait(), 1u);  // next deadline 60 ms, absolute: no drift from the late wake-up
  EXPECT_EQ(clock.now_ns(), 60'000'000);
}

TEST(HalTimer, ClockTimerOnAScaledClock) {
  hal::ScaledClock clock(50.0, 0);
  hal::ClockPeriodicTimer timer(clock, 10'000'000, 0);  // 100 Hz simulated, 5 kHz real
  uint64_t total = 0;
  const int64_t t0 = clock.now_ns();
  for (int i = 0; i < 20; ++i) total += timer.wait();
  const int64_t elapsed = clock.now_ns() - t0;
  EXPECT_GE(total, 20u);
  EXPECT_GE(elapsed, 190'000'000);
  EXPECT_EQ(timer.missed_ticks(), total - 20);
}
