// ElbowTracker: the one object the firmware and the host tools drive. One paired sample per tick in,
// angles + axes + state + quality out. Owns one orientation filter per IMU, the joint-axis
// estimator, the zero-pose detector and the angle decomposition. No heap after construction.
#pragma once

#include <cstdint>

#include "elbowcal/types.hpp"

namespace elbowcal {

enum class ArmSide : uint8_t { right, left };

enum class TrackerState : uint8_t {
  zeroing,      ///< waiting for / averaging the still zero pose
  calibrating,  ///< zero pose taken; axes not yet observable or not yet converged
  tracking,     ///< axes converged: angles are valid
};
const char* to_string(TrackerState s);

/// Why the axis estimator did not update on this tick (none = it stepped).
enum class HoldReason : uint8_t {
  none = 0,
  window_filling,   ///< fewer samples in the window than needed
  at_rest,          ///< both segments still: nothing to learn
  low_excitation,   ///< motion about one axis only: the other axis is unobservable
  degenerate_axes,  ///< a x R b near zero
  bad_sample,       ///< NaN/Inf input skipped
  step_rejected,    ///< the step did not lower the cost; kept the last good estimate
};
const char* to_string(HoldReason r);

struct TrackerOutput {
  double t_s = 0.0;
  TrackerState state = TrackerState::zeroing;
  bool angles_valid = false;         ///< false: the angle fields must not be printed
  double flexion_deg = 0.0;          ///< flexion(+)/extension(-) from the zero pose
  double pronation_deg = 0.0;        ///< pronation(+)/supination(-) from the zero pose
  double carrying_deg = 0.0;         ///< residual about a x b: carrying-angle deviation (quality signal)
  bool axes_valid = false;           ///< an axis estimate exists (may still be unconverged)
  Vec3 flexion_axis_upper = Vec3::UnitX();  ///< unit flexion axis in IMU1 (upper arm) frame
  Vec3 pronation_axis_fore = Vec3::UnitX(); ///< unit pronation axis in IMU2 (forearm) frame
  double quality = 0.0;              ///< 0..1, confidence in the current angles
  HoldReason hold = HoldReason::none;
};

struct TrackerParams {
  double sample_rate_hz = 100.0;     ///< tick rate [Hz]
  ArmSide side = ArmSide::right;     ///< selects the pronation sign convention
};

/// Summary figures for a run, for the replay's stderr summary.
struct TrackerSummary {
  uint64_t ticks = 0;
  uint64_t skipped_samples = 0;      ///< NaN/Inf or otherwise rejected inputs
  bool zero_pose_taken = false;
  double zero_pose_t_s = 0.0;        ///< time the zero pose was captured
  bool motion_started = false;
  double motion_onset_t_s = 0.0;     ///< first motion after the zero pose
  bool converged = false;
  double converged_t_s = 0.0;        ///< time the state first became tracking
};

class ElbowTracker {
 public:
  explicit ElbowTracker(const TrackerParams& params = {});
  /// One tick. Never throws, never allocates, never returns NaN in a valid field.
  TrackerOutput tick(const PairedSample& sample);
  /// Re-zero: the next still pose becomes the new zero (button, SIGUSR1).
  void request_rezero();
  const TrackerSummary& summary() const { return summary_; }
  const TrackerParams& params() const { return params_; }

 private:
  TrackerParams params_;
  TrackerSummary summary_;
};

}  // namespace elbowcal
