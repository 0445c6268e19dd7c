// libgpiod implementations of EdgeEventSource (data-ready lines, the button) and DigitalOutput (the
// LED). CMake selects the libgpiod 1.6 (v1 API) or 2.x source from the pkg-config version
// (ELBOWCAL_GPIOD_API = 1 or 2). Edge timestamps are the kernel's CLOCK_MONOTONIC ones (v1 uAPI:
// monotonic since Linux 5.7; v2: requested explicitly). With 2.x, lost events are detected from gaps
// in the line sequence numbers; 1.6 cannot detect them.
#pragma once

#include <cstdint>
#include <memory>

#include "elbowcal/hal/error.hpp"
#include "elbowcal/hal/gpio.hpp"

namespace elbowcal::hal {

enum class EdgeKind : uint8_t { rising, falling, both };
enum class Bias : uint8_t { as_is, disabled, pull_up, pull_down };

struct GpioInputOptions {
  EdgeKind edges = EdgeKind::rising;  ///< which edges are delivered; data-ready: rising
  Bias bias = Bias::as_is;            ///< button to ground: pull_up
  bool active_low = false;            ///< invert level and edge direction (button to ground: true)
  const char* consumer = "elbowd";    ///< label shown by gpioinfo
};

/// The libgpiod API this build uses (1 or 2; set by CMake from the pkg-config version).
int libgpiod_api();

class LinuxGpioInput final : public EdgeEventSource {
 public:
  /// chip: "/dev/gpiochip0" or "gpiochip0"; offset: line number on that chip. nullptr on failure
  /// with `error` naming the chip, the line and the errno text.
  static std::unique_ptr<LinuxGpioInput> open(const char* chip, unsigned offset, ErrorText& error,
                                              const GpioInputOptions& options = {});
  ~LinuxGpioInput() override;
  LinuxGpioInput(const LinuxGpioInput&) = delete;
  LinuxGpioInput& operator=(const LinuxGpioInput&) = delete;

  Wait wait_edge(int64_t timeout_ns, EdgeEvent& event) override;
  bool level() override;
  uint64_t dropped_events() const override { return dropped_; }
  int event_fd() const override;
  const char* name() const override { return name_; }
  const char* last_error() const override { return error_.c_str(); }

  struct Impl;  ///< the libgpiod objects (gpiod_v1.cpp / gpiod_v2.cpp)

 private:
  explicit LinuxGpioInput(Impl* impl) : impl_(impl) {}
  friend struct Impl;
  Impl* impl_;
  char name_[96] = {};
  uint64_t dropped_ = 0;
  ErrorText error_;
};

class LinuxGpioOutput final : public DigitalOutput {
 public:
  static std::unique_ptr<LinuxGpioOutput> open(const char* chip, unsigned offset, bool initial_on,
                                               ErrorText& error, const char* consumer = "elbowd",
                                               bool active_low = false);
  ~LinuxGpioOutput() override;
  LinuxGpioOutput(const LinuxGpioOutput&) = delete;
  LinuxGpioOutput& operator=(const LinuxGpioOutput&) = delete;

  bool set(bool on) override;
  const char* last_error() const override { return error_.c_str(); }
  const char* name() const { return name_; }

  struct Impl;

 private:
  explicit LinuxGpioOutput(Impl* impl) : impl_(impl) {}
  friend struct Impl;
  Impl* impl_;
  char name_[96] = {};
  ErrorText error_;
};

}  // namespace elbowcal::hal
