// TEMPORARY during bring-up: replaced by the real tracker once filter, estimator and angles land.
#include "elbowcal/tracker.hpp"

namespace elbowcal {

const char* to_string(TrackerState s) {
  switch (s) {
    case TrackerState::zeroing: return "zeroing";
    case TrackerState::calibrating: return "calibrating";
    case TrackerState::tracking: return "tracking";
  }
  return "?";
}

const char* to_string(HoldReason r) {
  switch (r) {
    case HoldReason::none: return "none";
    case HoldReason::window_filling: return "window_filling";
    case HoldReason::at_rest: return "at_rest";
    case HoldReason::low_excitation: return "low_excitation";
    case HoldReason::degenerate_axes: return "degenerate_axes";
    case HoldReason::bad_sample: return "bad_sample";
    case HoldReason::step_rejected: return "step_rejected";
  }
  return "?";
}

ElbowTracker::ElbowTracker(const TrackerParams& params) : params_(params) {}

TrackerOutput ElbowTracker::tick(const PairedSample& sample) {
  ++summary_.ticks;
  TrackerOutput out;
  out.t_s = sample.t_s;
  return out;
}

void ElbowTracker::request_rezero() {}

}  // namespace elbowcal
