// Narrow GPIO, clock and timer interfaces. Linux implementations: libgpiod (linux_gpio.hpp) and
// clock_gettime/timerfd (clock.hpp). Chip models provide simulated EdgeEventSources.
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>
#include <span>

namespace elbowcal::hal {

/// One edge on a line.
struct EdgeEvent {
  int64_t t_ns = 0;     ///< CLOCK_MONOTONIC time of the edge [ns], taken by the kernel in hard-IRQ
                        ///< context (simulated lines: the exact simulated edge time)
  bool rising = true;   ///< true: low->high; false: high->low
};

/// A data-ready line or a button: a digital input that delivers edges with the kernel's timestamp.
class EdgeEventSource {
 public:
  virtual ~EdgeEventSource() = default;
  enum class Wait : uint8_t { event, timeout, error };
  /// Wait up to timeout_ns (0 = poll without blocking) for the next requested edge. On Wait::event,
  /// `event` holds the kernel's timestamp of the edge, not the wake-up time.
  virtual Wait wait_edge(int64_t timeout_ns, EdgeEvent& event) = 0;
  /// Current level of the line (true = high / active).
  virtual bool level() = 0;
  /// Edges known to be lost (libgpiod 2.x: sequence-number gaps; simulated: queue overflow).
  /// libgpiod 1.6 cannot detect losses and reports 0.
  virtual uint64_t dropped_events() const { return 0; }
  /// A file descriptor that turns readable when an edge is queued (Linux lines), or -1 (simulated).
  virtual int event_fd() const { return -1; }
  /// Simulated lines: clock time [ns] of the earliest edge that is queued (then <= now) or will be
  /// queued next (INT64_MAX if none is scheduled). Real lines: -1 (unknown; use event_fd()).
  virtual int64_t next_edge_ns() const { return -1; }
  /// Name for messages, e.g. "/dev/gpiochip0 line 17" or "sim:upper INT1".
  virtual const char* name() const = 0;
  /// Text of the last failure ("" if none), naming the device and the errno text.
  virtual const char* last_error() const = 0;
};

/// A digital input with edge events (the zero-pose button) is the same thing.
using DigitalInput = EdgeEventSource;

class DigitalOutput {
 public:
  virtual ~DigitalOutput() = default;
  virtual bool set(bool on) = 0;  ///< false on failure (see last_error())
  virtual const char* last_error() const { return ""; }
};

/// A monotonic time base. Real: CLOCK_MONOTONIC. Simulated: scaled (faster than real time) or manual
/// (tests: sleep_until_ns advances the time instantly). Thread-safe.
class MonotonicClock {
 public:
  virtual ~MonotonicClock() = default;
  virtual int64_t now_ns() const = 0;  ///< current time [ns] (CLOCK_MONOTONIC for the real clock)
  /// Block until now_ns() >= t_ns (returns at once if already past).
  virtual void sleep_until_ns(int64_t t_ns) const = 0;
};

/// Absolute periodic timer. wait() returns the number of expirations since the last call (1 when on
/// time; above 1 means missed ticks, which are also added to missed_ticks()), or 0 on error.
class PeriodicTimer {
 public:
  virtual ~PeriodicTimer() = default;
  virtual uint64_t wait() = 0;
  /// Sum over all wait() calls of (expirations - 1).
  virtual uint64_t missed_ticks() const = 0;
  /// The period [ns].
  virtual int64_t period_ns() const = 0;
};

/// Wait on several edge sources at once (real lines through poll(2) on event_fd(), simulated lines
/// through next_edge_ns() and the clock). Returns Wait::event with `which` = index into `lines` of
/// the line that produced `event` (the earliest pending one among simulated lines), Wait::timeout
/// once clock.now_ns() passes now + timeout_ns, Wait::error if a line fails (which = that line).
/// No allocation; at most kMaxWaitLines lines. Mixing real and simulated lines needs the real clock.
inline constexpr std::size_t kMaxWaitLines = 8;
EdgeEventSource::Wait wait_any_edge(std::span<EdgeEventSource* const> lines, const MonotonicClock& clock,
                                    int64_t timeout_ns, std::size_t& which, EdgeEvent& event);

}  // namespace elbowcal::hal
