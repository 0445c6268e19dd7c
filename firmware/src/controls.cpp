#include "elbowcal/firmware/controls.hpp"

namespace elbowcal::firmware {

bool Debouncer::update(bool raw_pressed, int64_t now_ns) {
  if (!have_candidate_ || raw_pressed != candidate_) {
    // The raw level changed (a bounce or a real change): restart the stability timer.
    candidate_ = raw_pressed;
    candidate_since_ns_ = now_ns;
    have_candidate_ = true;
    return false;
  }
  if (candidate_ != stable_ && now_ns - candidate_since_ns_ >= params_.stable_ns) {
    stable_ = candidate_;
    return stable_;  // report presses, not releases
  }
  return false;
}

const char* to_string(LedMode m) {
  switch (m) {
    case LedMode::fault: return "fault";
    case LedMode::zeroing: return "zeroing";
    case LedMode::calibrating: return "calibrating";
    case LedMode::tracking: return "tracking";
    case LedMode::off: return "off";
  }
  return "?";
}

LedMode led_mode(TrackerState state, bool fault) {
  if (fault) return LedMode::fault;
  switch (state) {
    case TrackerState::zeroing: return LedMode::zeroing;
    case TrackerState::calibrating: return LedMode::calibrating;
    case TrackerState::tracking: return LedMode::tracking;
  }
  return LedMode::fault;
}

bool led_level(LedMode mode, int64_t t_ns) {
  constexpr int64_t kMs = 1'000'000;
  const int64_t t = t_ns < 0 ? 0 : t_ns;
  switch (mode) {
    case LedMode::fault: {
      const int64_t phase = (t / kMs) % 1000;  // two 100 ms flashes, 100 ms apart, then 700 ms dark
      return phase < 100 || (phase >= 200 && phase < 300);
    }
    case LedMode::zeroing: return (t / kMs) % 1000 < 500;
    case LedMode::calibrating: return (t / kMs) % 250 < 125;
    case LedMode::tracking: return true;
    case LedMode::off: return false;
  }
  return false;
}

}  // namespace elbowcal::firmware
