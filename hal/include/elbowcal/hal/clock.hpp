// Clocks and periodic timers: the Linux ones (CLOCK_MONOTONIC, timerfd) and the simulated ones used
// by `elbowd --simulate` and the tests (a scaled clock for faster-than-real-time runs, a manual clock
// whose sleeps advance time instantly, and a periodic timer over any clock).
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>

#include "elbowcal/hal/error.hpp"
#include "elbowcal/hal/gpio.hpp"

namespace elbowcal::hal {

/// CLOCK_MONOTONIC; sleeps with clock_nanosleep(TIMER_ABSTIME).
class SystemClock final : public MonotonicClock {
 public:
  int64_t now_ns() const override;
  void sleep_until_ns(int64_t t_ns) const override;
};

/// Simulated time running `speed` times faster than CLOCK_MONOTONIC, starting at start_ns when
/// constructed: now = start_ns + speed * (monotonic - monotonic_at_construction).
class ScaledClock final : public MonotonicClock {
 public:
  /// speed > 0 (1 = real time).
  explicit ScaledClock(double speed, int64_t start_ns = 0);
  int64_t now_ns() const override;
  void sleep_until_ns(int64_t t_ns) const override;
  double speed() const { return speed_; }

 private:
  double speed_;
  int64_t start_ns_;
  int64_t origin_monotonic_ns_;
};

/// Test clock: time moves only through advance_ns()/set_ns()/sleep_until_ns() (which jumps to the
/// target at once, never backwards). Thread-safe.
class ManualClock final : public MonotonicClock {
 public:
  explicit ManualClock(int64_t start_ns = 0) : now_(start_ns) {}
  int64_t now_ns() const override { return now_.load(std::memory_order_acquire); }
  void sleep_until_ns(int64_t t_ns) const override;
  void advance_ns(int64_t dt_ns) { sleep_until_ns(now_ns() + dt_ns); }
  void set_ns(int64_t t_ns) { sleep_until_ns(t_ns); }

 private:
  mutable std::atomic<int64_t> now_;
};

/// timerfd on CLOCK_MONOTONIC, armed with TFD_TIMER_ABSTIME so that the ticks do not drift with the
/// wake-up latency. A read count above 1 means missed ticks; they are counted.
class TimerFdPeriodicTimer final : public PeriodicTimer {
 public:
  /// First expiry at first_expiry_ns (CLOCK_MONOTONIC, absolute; <= 0: now + period), then every
  /// period_ns. nullptr on failure with `error` naming the cause and the errno text.
  static std::unique_ptr<TimerFdPeriodicTimer> open(int64_t period_ns, int64_t first_expiry_ns,
                                                    ErrorText& error);
  ~TimerFdPeriodicTimer() override;
  TimerFdPeriodicTimer(const TimerFdPeriodicTimer&) = delete;
  TimerFdPeriodicTimer& operator=(const TimerFdPeriodicTimer&) = delete;

  uint64_t wait() override;
  uint64_t missed_ticks() const override { return missed_; }
  int64_t period_ns() const override { return period_ns_; }
  int fd() const { return fd_; }
  const char* last_error() const { return error_.c_str(); }

 private:
  TimerFdPeriodicTimer(int fd, int64_t period_ns) : fd_(fd), period_ns_(period_ns) {}
  int fd_;
  int64_t period_ns_;
  uint64_t missed_ = 0;
  ErrorText error_;
};

/// A periodic timer over any MonotonicClock (simulated time): deadlines first + k * period, missed
/// ticks counted the same way as the timerfd's.
class ClockPeriodicTimer final : public PeriodicTimer {
 public:
  ClockPeriodicTimer(const MonotonicClock& clock, int64_t period_ns, int64_t first_expiry_ns);
  uint64_t wait() override;
  uint64_t missed_ticks() const override { return missed_; }
  int64_t period_ns() const override { return period_ns_; }

 private:
  const MonotonicClock& clock_;
  int64_t period_ns_;
  int64_t next_expiry_ns_;
  uint64_t missed_ = 0;
};

}  // namespace elbowcal::hal
