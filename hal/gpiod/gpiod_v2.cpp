// libgpiod 2.x implementation of LinuxGpioInput / LinuxGpioOutput. Selected by CMake when pkg-config
// reports libgpiod >= 2. Edge events come through an edge-event buffer; each carries the line's
// sequence number, so a gap means the kernel's event FIFO overflowed and events were lost.
#include <gpiod.h>

#include <cerrno>
#include <cstring>

#include "../src/errno_text.hpp"
#include "elbowcal/hal/linux_gpio.hpp"
#include "gpiod_common.hpp"

#if ELBOWCAL_GPIOD_API != 2
#error "gpiod_v2.cpp is the libgpiod 2.x implementation; CMake must select gpiod_v1.cpp for 1.x"
#endif

namespace elbowcal::hal {
namespace {

constexpr std::size_t kEventBufferCapacity = 16;   ///< user-space buffer [events]
constexpr std::size_t kKernelEventBuffer = 64;     ///< kernel FIFO per request [events]

gpiod_line_bias to_gpiod(Bias bias) {
  switch (bias) {
    case Bias::as_is: return GPIOD_LINE_BIAS_AS_IS;
    case Bias::disabled: return GPIOD_LINE_BIAS_DISABLED;
    case Bias::pull_up: return GPIOD_LINE_BIAS_PULL_UP;
    case Bias::pull_down: return GPIOD_LINE_BIAS_PULL_DOWN;
  }
  return GPIOD_LINE_BIAS_AS_IS;
}

gpiod_line_edge to_gpiod(EdgeKind edges) {
  switch (edges) {
    case EdgeKind::rising: return GPIOD_LINE_EDGE_RISING;
    case EdgeKind::falling: return GPIOD_LINE_EDGE_FALLING;
    case EdgeKind::both: return GPIOD_LINE_EDGE_BOTH;
  }
  return GPIOD_LINE_EDGE_RISING;
}

/// libgpiod 2 opens chips by path only: "gpiochip0" -> "/dev/gpiochip0".
void chip_path(char* out, std::size_t size, const char* chip) {
  if (chip[0] == '/') std::snprintf(out, size, "%s", chip);
  else std::snprintf(out, size, "/dev/%s", chip);
}

/// Requests one line with `settings`; nullptr with `error` set on failure. Frees nothing it was given.
gpiod_line_request* request_line(const char* chip_name, unsigned offset, gpiod_line_settings* settings,
                                 const char* consumer, const char* name, ErrorText& error) {
  char buf[96];
  char path[96];
  chip_path(path, sizeof path, chip_name);
  gpiod_chip* chip = gpiod_chip_open(path);
  if (chip == nullptr) {
    const int err = errno;
    error.set("%s: gpiod_chip_open(%s): %s", name, path, detail::errno_text(err, buf, sizeof buf));
    return nullptr;
  }
  gpiod_line_config* line_config = gpiod_line_config_new();
  gpiod_request_config* request_config = gpiod_request_config_new();
  gpiod_line_request* request = nullptr;
  if (line_config == nullptr || request_config == nullptr) {
    error.set("%s: out of memory creating the line request", name);
  } else if (gpiod_line_config_add_line_settings(line_config, &offset, 1, settings) < 0) {
    const int err = errno;
    error.set("%s: gpiod_line_config_add_line_settings: %s", name, detail::errno_text(err, buf, sizeof buf));
  } else {
    gpiod_request_config_set_consumer(request_config, consumer);
    gpiod_request_config_set_event_buffer_size(request_config, kKernelEventBuffer);
    request = gpiod_chip_request_lines(chip, request_config, line_config);
    if (request == nullptr) {
      const int err = errno;
      error.set("%s: gpiod_chip_request_lines: %s", name, detail::errno_text(err, buf, sizeof buf));
    }
  }
  if (request_config != nullptr) gpiod_request_config_free(request_config);
  if (line_config != nullptr) gpiod_line_config_free(line_config);
  // The request keeps its own file descriptor; the chip handle is no longer needed.
  gpiod_chip_close(chip);
  return request;
}

}  // namespace

struct LinuxGpioInput::Impl {
  gpiod_line_request* request = nullptr;
  gpiod_edge_event_buffer* buffer = nullptr;
  unsigned offset = 0;
  int buffered = 0;                 ///< events read into buffer
  int next = 0;                     ///< next event to hand out
  unsigned long last_seqno = 0;     ///< 0: none seen yet (line seqnos start at 1)
};
struct LinuxGpioOutput::Impl {
  gpiod_line_request* request = nullptr;
  unsigned offset = 0;
};

int libgpiod_api() { return 2; }

std::unique_ptr<LinuxGpioInput> LinuxGpioInput::open(const char* chip, unsigned offset, ErrorText& error,
                                                     const GpioInputOptions& options) {
  char name[96];
  detail::gpio_line_name(name, sizeof name, chip, offset);
  gpiod_line_settings* settings = gpiod_line_settings_new();
  if (settings == nullptr) {
    error.set("%s: out of memory creating line settings", name);
    return nullptr;
  }
  gpiod_line_settings_set_direction(settings, GPIOD_LINE_DIRECTION_INPUT);
  gpiod_line_settings_set_edge_detection(settings, to_gpiod(options.edges));
  gpiod_line_settings_set_bias(settings, to_gpiod(options.bias));
  gpiod_line_settings_set_active_low(settings, options.active_low);
  gpiod_line_settings_set_event_clock(settings, GPIOD_LINE_CLOCK_MONOTONIC);
  gpiod_line_request* request = request_line(chip, offset, settings, options.consumer, name, error);
  gpiod_line_settings_free(settings);
  if (request == nullptr) return nullptr;
  gpiod_edge_event_buffer* buffer = gpiod_edge_event_buffer_new(kEventBufferCapacity);
  if (buffer == nullptr) {
    error.set("%s: out of memory creating the edge-event buffer", name);
    gpiod_line_request_release(request);
    return nullptr;
  }
  auto* impl = new Impl;
  impl->request = request;
  impl->buffer = buffer;
  impl->offset = offset;
  std::unique_ptr<LinuxGpioInput> input(new LinuxGpioInput(impl));
  std::snprintf(input->name_, sizeof input->name_, "%s", name);
  return input;
}

LinuxGpioInput::~LinuxGpioInput() {
  if (impl_ != nullptr) {
    gpiod_edge_event_buffer_free(impl_->buffer);
    gpiod_line_request_release(impl_->request);
    delete impl_;
  }
}

EdgeEventSource::Wait LinuxGpioInput::wait_edge(int64_t timeout_ns, EdgeEvent& event) {
  char buf[96];
  if (impl_->next >= impl_->buffered) {
    const int r = gpiod_line_request_wait_edge_events(impl_->request, timeout_ns < 0 ? 0 : timeout_ns);
    if (r == 0) return Wait::timeout;
    if (r < 0) {
      const int err = errno;
      if (err == EINTR) return Wait::timeout;
      error_.set("%s: gpiod_line_request_wait_edge_events: %s", name_, detail::errno_text(err, buf, sizeof buf));
      return Wait::error;
    }
    const int n = gpiod_line_request_read_edge_events(impl_->request, impl_->buffer, kEventBufferCapacity);
    if (n < 0) {
      const int err = errno;
      error_.set("%s: gpiod_line_request_read_edge_events: %s", name_, detail::errno_text(err, buf, sizeof buf));
      return Wait::error;
    }
    impl_->buffered = n;
    impl_->next = 0;
    if (n == 0) return Wait::timeout;
  }
  gpiod_edge_event* raw = gpiod_edge_event_buffer_get_event(impl_->buffer, static_cast<unsigned long>(impl_->next++));
  const unsigned long seqno = gpiod_edge_event_get_line_seqno(raw);
  // Consecutive events on one line have consecutive sequence numbers; a jump means lost events.
  if (impl_->last_seqno != 0 && seqno > impl_->last_seqno + 1) dropped_ += seqno - impl_->last_seqno - 1;
  impl_->last_seqno = seqno;
  event.t_ns = static_cast<int64_t>(gpiod_edge_event_get_timestamp_ns(raw));
  event.rising = gpiod_edge_event_get_event_type(raw) == GPIOD_EDGE_EVENT_RISING_EDGE;
  return Wait::event;
}

bool LinuxGpioInput::level() {
  const gpiod_line_value v = gpiod_line_request_get_value(impl_->request, impl_->offset);
  if (v == GPIOD_LINE_VALUE_ERROR) {
    const int err = errno;
    char buf[96];
    error_.set("%s: gpiod_line_request_get_value: %s", name_, detail::errno_text(err, buf, sizeof buf));
    return false;
  }
  return v == GPIOD_LINE_VALUE_ACTIVE;
}

int LinuxGpioInput::event_fd() const { return gpiod_line_request_get_fd(impl_->request); }

std::unique_ptr<LinuxGpioOutput> LinuxGpioOutput::open(const char* chip, unsigned offset, bool initial_on,
                                                       ErrorText& error, const char* consumer, bool active_low) {
  char name[96];
  detail::gpio_line_name(name, sizeof name, chip, offset);
  gpiod_line_settings* settings = gpiod_line_settings_new();
  if (settings == nullptr) {
    error.set("%s: out of memory creating line settings", name);
    return nullptr;
  }
  gpiod_line_settings_set_direction(settings, GPIOD_LINE_DIRECTION_OUTPUT);
  gpiod_line_settings_set_active_low(settings, active_low);
  gpiod_line_settings_set_output_value(settings, initial_on ? GPIOD_LINE_VALUE_ACTIVE : GPIOD_LINE_VALUE_INACTIVE);
  gpiod_line_request* request = request_line(chip, offset, settings, consumer, name, error);
  gpiod_line_settings_free(settings);
  if (request == nullptr) return nullptr;
  auto* impl = new Impl;
  impl->request = request;
  impl->offset = offset;
  std::unique_ptr<LinuxGpioOutput> output(new LinuxGpioOutput(impl));
  std::snprintf(output->name_, sizeof output->name_, "%s", name);
  return output;
}

LinuxGpioOutput::~LinuxGpioOutput() {
  if (impl_ != nullptr) {
    gpiod_line_request_release(impl_->request);
    delete impl_;
  }
}

bool LinuxGpioOutput::set(bool on) {
  if (gpiod_line_request_set_value(impl_->request, impl_->offset,
                                   on ? GPIOD_LINE_VALUE_ACTIVE : GPIOD_LINE_VALUE_INACTIVE) < 0) {
    const int err = errno;
    char buf[96];
    error_.set("%s: gpiod_line_request_set_value: %s", name_, detail::errno_text(err, buf, sizeof buf));
    return false;
  }
  return true;
}

}  // namespace elbowcal::hal
