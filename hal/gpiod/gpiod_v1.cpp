// libgpiod 1.5/1.6 (v1 API) implementation of LinuxGpioInput / LinuxGpioOutput. Selected by CMake
// when pkg-config reports libgpiod < 2 (Debian 12: 1.6.3).
#include <gpiod.h>

#include <cerrno>
#include <ctime>

#include "../src/errno_text.hpp"
#include "elbowcal/hal/linux_gpio.hpp"
#include "gpiod_common.hpp"

#if ELBOWCAL_GPIOD_API != 1
#error "gpiod_v1.cpp is the libgpiod 1.x implementation; CMake must select gpiod_v2.cpp for 2.x"
#endif

namespace elbowcal::hal {

struct LinuxGpioInput::Impl {
  gpiod_chip* chip = nullptr;
  gpiod_line* line = nullptr;
};
struct LinuxGpioOutput::Impl {
  gpiod_chip* chip = nullptr;
  gpiod_line* line = nullptr;
};

int libgpiod_api() { return 1; }

namespace {

int bias_flags(Bias bias) {
  switch (bias) {
    case Bias::as_is: return 0;
    case Bias::disabled: return GPIOD_LINE_REQUEST_FLAG_BIAS_DISABLE;
    case Bias::pull_up: return GPIOD_LINE_REQUEST_FLAG_BIAS_PULL_UP;
    case Bias::pull_down: return GPIOD_LINE_REQUEST_FLAG_BIAS_PULL_DOWN;
  }
  return 0;
}

/// Opens by path, name, label or number (gpiod_chip_open_lookup) and gets the line.
bool open_line(const char* chip_name, unsigned offset, gpiod_chip*& chip, gpiod_line*& line, ErrorText& error,
               const char* name) {
  char buf[96];
  chip = gpiod_chip_open_lookup(chip_name);
  if (chip == nullptr) {
    const int err = errno;
    error.set("%s: gpiod_chip_open_lookup: %s", name, detail::errno_text(err, buf, sizeof buf));
    return false;
  }
  line = gpiod_chip_get_line(chip, offset);
  if (line == nullptr) {
    const int err = errno;
    error.set("%s: gpiod_chip_get_line (chip has %u lines): %s", name, gpiod_chip_num_lines(chip),
              detail::errno_text(err, buf, sizeof buf));
    gpiod_chip_close(chip);
    chip = nullptr;
    return false;
  }
  return true;
}

}  // namespace

std::unique_ptr<LinuxGpioInput> LinuxGpioInput::open(const char* chip, unsigned offset, ErrorText& error,
                                                     const GpioInputOptions& options) {
  char name[96];
  detail::gpio_line_name(name, sizeof name, chip, offset);
  auto* impl = new Impl;
  if (!open_line(chip, offset, impl->chip, impl->line, error, name)) {
    delete impl;
    return nullptr;
  }
  const int flags = bias_flags(options.bias) | (options.active_low ? GPIOD_LINE_REQUEST_FLAG_ACTIVE_LOW : 0);
  int r = -1;
  switch (options.edges) {
    case EdgeKind::rising: r = gpiod_line_request_rising_edge_events_flags(impl->line, options.consumer, flags); break;
    case EdgeKind::falling: r = gpiod_line_request_falling_edge_events_flags(impl->line, options.consumer, flags); break;
    case EdgeKind::both: r = gpiod_line_request_both_edges_events_flags(impl->line, options.consumer, flags); break;
  }
  if (r < 0) {
    const int err = errno;
    char buf[96];
    error.set("%s: request edge events: %s", name, detail::errno_text(err, buf, sizeof buf));
    gpiod_chip_close(impl->chip);
    delete impl;
    return nullptr;
  }
  std::unique_ptr<LinuxGpioInput> input(new LinuxGpioInput(impl));
  std::snprintf(input->name_, sizeof input->name_, "%s", name);
  return input;
}

LinuxGpioInput::~LinuxGpioInput() {
  if (impl_ != nullptr) {
    gpiod_line_release(impl_->line);
    gpiod_chip_close(impl_->chip);
    delete impl_;
  }
}

EdgeEventSource::Wait LinuxGpioInput::wait_edge(int64_t timeout_ns, EdgeEvent& event) {
  char buf[96];
  if (timeout_ns < 0) timeout_ns = 0;
  timespec timeout{};
  timeout.tv_sec = static_cast<time_t>(timeout_ns / 1'000'000'000);
  timeout.tv_nsec = static_cast<long>(timeout_ns % 1'000'000'000);
  const int r = gpiod_line_event_wait(impl_->line, &timeout);
  if (r == 0) return Wait::timeout;
  if (r < 0) {
    const int err = errno;
    if (err == EINTR) return Wait::timeout;  // a signal: the caller checks its stop flag
    error_.set("%s: gpiod_line_event_wait: %s", name_, detail::errno_text(err, buf, sizeof buf));
    return Wait::error;
  }
  gpiod_line_event raw{};
  if (gpiod_line_event_read(impl_->line, &raw) < 0) {
    const int err = errno;
    error_.set("%s: gpiod_line_event_read: %s", name_, detail::errno_text(err, buf, sizeof buf));
    return Wait::error;
  }
  // uAPI v1 stamps events with CLOCK_MONOTONIC since Linux 5.7 (CLOCK_REALTIME before).
  event.t_ns = static_cast<int64_t>(raw.ts.tv_sec) * 1'000'000'000 + raw.ts.tv_nsec;
  event.rising = raw.event_type == GPIOD_LINE_EVENT_RISING_EDGE;
  return Wait::event;
}

bool LinuxGpioInput::level() {
  const int v = gpiod_line_get_value(impl_->line);
  if (v < 0) {
    const int err = errno;
    char buf[96];
    error_.set("%s: gpiod_line_get_value: %s", name_, detail::errno_text(err, buf, sizeof buf));
    return false;
  }
  return v == 1;
}

int LinuxGpioInput::event_fd() const { return gpiod_line_event_get_fd(impl_->line); }

std::unique_ptr<LinuxGpioOutput> LinuxGpioOutput::open(const char* chip, unsigned offset, bool initial_on,
                                                       ErrorText& error, const char* consumer, bool active_low) {
  char name[96];
  detail::gpio_line_name(name, sizeof name, chip, offset);
  auto* impl = new Impl;
  if (!open_line(chip, offset, impl->chip, impl->line, error, name)) {
    delete impl;
    return nullptr;
  }
  const int flags = active_low ? GPIOD_LINE_REQUEST_FLAG_ACTIVE_LOW : 0;
  if (gpiod_line_request_output_flags(impl->line, consumer, flags, initial_on ? 1 : 0) < 0) {
    const int err = errno;
    char buf[96];
    error.set("%s: request output: %s", name, detail::errno_text(err, buf, sizeof buf));
    gpiod_chip_close(impl->chip);
    delete impl;
    return nullptr;
  }
  std::unique_ptr<LinuxGpioOutput> output(new LinuxGpioOutput(impl));
  std::snprintf(output->name_, sizeof output->name_, "%s", name);
  return output;
}

LinuxGpioOutput::~LinuxGpioOutput() {
  if (impl_ != nullptr) {
    gpiod_line_release(impl_->line);
    gpiod_chip_close(impl_->chip);
    delete impl_;
  }
}

bool LinuxGpioOutput::set(bool on) {
  if (gpiod_line_set_value(impl_->line, on ? 1 : 0) < 0) {
    const int err = errno;
    char buf[96];
    error_.set("%s: gpiod_line_set_value: %s", name_, detail::errno_text(err, buf, sizeof buf));
    return false;
  }
  return true;
}

}  // namespace elbowcal::hal
