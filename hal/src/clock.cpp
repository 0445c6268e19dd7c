#include "elbowcal/hal/clock.hpp"

#include <sys/timerfd.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <ctime>

#include "errno_text.hpp"

namespace elbowcal::hal {
namespace {

constexpr int64_t kNsPerS = 1'000'000'000;

int64_t monotonic_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * kNsPerS + ts.tv_nsec;
}

timespec to_timespec(int64_t t_ns) {
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(t_ns / kNsPerS);
  ts.tv_nsec = static_cast<long>(t_ns % kNsPerS);
  return ts;
}

void sleep_until_monotonic(int64_t t_ns) {
  if (t_ns <= 0) return;
  const timespec ts = to_timespec(t_ns);
  // Restart after signals: the caller asked for an absolute instant.
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

}  // namespace

int64_t SystemClock::now_ns() const { return monotonic_ns(); }

void SystemClock::sleep_until_ns(int64_t t_ns) const { sleep_until_monotonic(t_ns); }

ScaledClock::ScaledClock(double speed, int64_t start_ns)
    : speed_(speed > 0.0 ? speed : 1.0), start_ns_(start_ns), origin_monotonic_ns_(monotonic_ns()) {}

int64_t ScaledClock::now_ns() const {
  const double elapsed = static_cast<double>(monotonic_ns() - origin_monotonic_ns_);
  return start_ns_ + static_cast<int64_t>(std::floor(elapsed * speed_));
}

void ScaledClock::sleep_until_ns(int64_t t_ns) const {
  // Converting back may round down by a nanosecond; loop until the scaled time has arrived.
  while (now_ns() < t_ns) {
    const double real_offset = std::ceil(static_cast<double>(t_ns - start_ns_) / speed_);
    sleep_until_monotonic(origin_monotonic_ns_ + static_cast<int64_t>(real_offset) + 1);
  }
}

void ManualClock::sleep_until_ns(int64_t t_ns) const {
  int64_t current = now_.load(std::memory_order_acquire);
  while (current < t_ns &&
         !now_.compare_exchange_weak(current, t_ns, std::memory_order_acq_rel, std::memory_order_acquire)) {
  }
}

std::unique_ptr<TimerFdPeriodicTimer> TimerFdPeriodicTimer::open(int64_t period_ns, int64_t first_expiry_ns,
                                                                 ErrorText& error) {
  char buf[128];
  if (period_ns <= 0) {
    error.set("timerfd: period %lld ns must be positive", static_cast<long long>(period_ns));
    return nullptr;
  }
  const int fd = timerfd_create(CLOCK_MONOTONIC, TFD_CLOEXEC);
  if (fd < 0) {
    const int err = errno;
    error.set("timerfd_create(CLOCK_MONOTONIC): %s", detail::errno_text(err, buf, sizeof buf));
    return nullptr;
  }
  if (first_expiry_ns <= 0) first_expiry_ns = monotonic_ns() + period_ns;
  itimerspec spec{};
  spec.it_interval = to_timespec(period_ns);
  spec.it_value = to_timespec(first_expiry_ns);
  if (timerfd_settime(fd, TFD_TIMER_ABSTIME, &spec, nullptr) != 0) {
    const int err = errno;
    error.set("timerfd_settime(TFD_TIMER_ABSTIME, period %lld ns): %s", static_cast<long long>(period_ns),
              detail::errno_text(err, buf, sizeof buf));
    ::close(fd);
    return nullptr;
  }
  return std::unique_ptr<TimerFdPeriodicTimer>(new TimerFdPeriodicTimer(fd, period_ns));
}

TimerFdPeriodicTimer::~TimerFdPeriodicTimer() {
  if (fd_ >= 0) ::close(fd_);
}

uint64_t TimerFdPeriodicTimer::wait() {
  uint64_t expirations = 0;
  for (;;) {
    const ssize_t n = ::read(fd_, &expirations, sizeof expirations);
    if (n == static_cast<ssize_t>(sizeof expirations)) break;
    const int err = errno;
    if (n < 0 && err == EINTR) continue;
    char buf[128];
    error_.set("timerfd read: %s", n < 0 ? detail::errno_text(err, buf, sizeof buf) : "short read");
    return 0;
  }
  if (expirations > 1) missed_ += expirations - 1;
  return expirations;
}

ClockPeriodicTimer::ClockPeriodicTimer(const MonotonicClock& clock, int64_t period_ns, int64_t first_expiry_ns)
    : clock_(clock), period_ns_(period_ns > 0 ? period_ns : 1), next_expiry_ns_(first_expiry_ns) {
  if (next_expiry_ns_ <= 0) next_expiry_ns_ = clock_.now_ns() + period_ns_;
}

uint64_t ClockPeriodicTimer::wait() {
  int64_t now = clock_.now_ns();
  if (now < next_expiry_ns_) {
    clock_.sleep_until_ns(next_expiry_ns_);
    now = clock_.now_ns();
  }
  // Every deadline in (previous, now] counts, as the timerfd's expiration count does.
  const auto expirations = static_cast<uint64_t>((now - next_expiry_ns_) / period_ns_) + 1;
  next_expiry_ns_ += static_cast<int64_t>(expirations) * period_ns_;
  missed_ += expirations - 1;
  return expirations;
}

}  // namespace elbowcal::hal
