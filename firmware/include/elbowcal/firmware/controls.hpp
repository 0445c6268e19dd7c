// The wearer's controls: the debounced zero-pose button and the status LED's blink patterns. Pure
// logic on (level, time) so it is tested without GPIO; the control thread feeds it.
#pragma once

#include <cstdint>

#include "elbowcal/tracker.hpp"

namespace elbowcal::firmware {

struct DebounceParams {
  int64_t stable_ns = 30'000'000;  ///< a new level counts once it held this long [ns]; default 30 ms
};

/// Debounces one button. update() is called with the raw level (true = pressed, after active-low
/// inversion) whenever it was sampled or an edge arrived; it reports each press exactly once.
class Debouncer {
 public:
  explicit Debouncer(const DebounceParams& params = {}) : params_(params) {}
  /// True exactly once per debounced press (released -> pressed transition).
  bool update(bool raw_pressed, int64_t now_ns);
  bool pressed() const { return stable_; }

 private:
  DebounceParams params_;
  bool stable_ = false;        ///< debounced level
  bool candidate_ = false;     ///< last raw level seen
  int64_t candidate_since_ns_ = 0;  ///< when the raw level last changed
  bool have_candidate_ = false;
};

/// What the LED shows, most urgent first.
enum class LedMode : uint8_t {
  fault,        ///< a sensor stalled or faulted: two short flashes every second
  zeroing,      ///< waiting for / taking the still zero pose: slow blink, 1 Hz, 50 %
  calibrating,  ///< moving, axes not converged: fast blink, 4 Hz, 50 %
  tracking,     ///< angles valid: steady on
  off,          ///< shutting down
};
const char* to_string(LedMode m);

/// The LED mode for a tracker state and the fault flag.
LedMode led_mode(TrackerState state, bool fault);

/// LED level at time t_ns (any monotonic clock) for a mode.
bool led_level(LedMode mode, int64_t t_ns);

}  // namespace elbowcal::firmware
