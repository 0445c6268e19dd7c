// ElbowTracker: the one object the firmware and the host tools drive. One paired sample per tick in,
// angles + axes + state + quality out. Owns one orientation filter per IMU, the joint-axis
// estimator, the zero-pose detector and the angle decomposition. No heap after construction, no
// exceptions, no I/O. Sign conventions: docs/angles.md; the state machine: docs/tracker.md.
#pragma once

#include <cstdint>

#include "elbowcal/elbow_angles.hpp"
#include "elbowcal/heading_monitor.hpp"
#include "elbowcal/joint_axis_estimator.hpp"
#include "elbowcal/orientation_filter.hpp"
#include "elbowcal/tracker_types.hpp"
#include "elbowcal/types.hpp"
#include "elbowcal/zero_pose.hpp"

namespace elbowcal {

/// Axis window length M [samples] (5 s at 100 Hz): a compile-time capacity.
constexpr int kTrackerAxisWindow = 500;

/// Summary figures for a run, for the replay's stderr summary.
struct TrackerSummary {
  uint64_t ticks = 0;
  uint64_t skipped_samples = 0;      ///< NaN/Inf or otherwise rejected inputs
  bool zero_pose_taken = false;
  double zero_pose_t_s = 0.0;        ///< time the (latest) zero pose was captured
  bool motion_started = false;
  double motion_onset_t_s = 0.0;     ///< first motion after the first zero pose
  bool converged = false;
  double converged_t_s = 0.0;        ///< time the state first became tracking
  bool flexion_sign_from_motion = false;   ///< false: too little excursion, estimator's sign kept
  bool pronation_sign_from_gravity = false;///< false: forearm near horizontal at zero pose
  uint32_t heading_source_switches = 0;    ///< auto: changes between magnetometer and constraint
  uint64_t constraint_heading_ticks = 0;   ///< ticks whose R(1<-2) heading came from the constraint
  bool magnetometer_handover = false;      ///< auto: the start phase (6d) handed over to the magnetometers
  double magnetometer_handover_t_s = 0.0;  ///< when it did
};

/// Mutable tracker state beyond the components' own (fixed size).
struct TrackerInternalState {
  TrackerState state = TrackerState::zeroing;
  bool have_axis_reference = false;
  Vec3 flexion_reference = Vec3::UnitX();    ///< last output flexion axis (sign continuity)
  Vec3 pronation_reference = Vec3::UnitX();  ///< last output pronation axis (sign continuity)
  double flexion_sum_rad = 0.0;      ///< sum of raw flexion since the zero pose (sign decision)
  uint64_t flexion_count = 0;
  bool flexion_sign_locked = false;
  double flexion_sign = 1.0;         ///< +1 or -1 applied to the estimator-continuous axis
  bool pronation_sign_locked = false;
  double pronation_sign = 1.0;       ///< +1 or -1 making b proximal
  double carrying_abs_smoothed_rad = 0.0;
  bool zero_pose_valid = false;
  bool zero_at_requested = false;  ///< TrackerParams::zero_at_t_s has been reached
  Mat3 zero_upper_from_fore = Mat3::Identity();
  Vec3 zero_acc_dir_fore = Vec3::UnitZ();
  Mat3 zero_raw_upper_from_fore = Mat3::Identity();  ///< R1^T R2 at the zero pose (delta = 0)
  Vec3 zero_acc_dir_upper = Vec3::UnitZ();  ///< vertical in IMU1 at the zero pose (delta's axis)
  bool zero_heading_known = false;  ///< the zero pose has had delta applied
  double zero_heading_cos_sum = 0.0;  ///< since convergence: sum of rating * cos(window delta)
  double zero_heading_sin_sum = 0.0;  ///< since convergence: sum of rating * sin(window delta)
  bool smoothing_started = false;
  double smoothing_weight = 0.0;  ///< 1 - (1 - alpha)^k after k smoothing steps (bias correction)
  Vec3 flexion_smoothed = Vec3::UnitX();    ///< continuity-signed, low-passed estimator axis (IMU1)
  Vec3 pronation_smoothed = Vec3::UnitX();  ///< continuity-signed, low-passed estimator axis (IMU2)
  bool have_previous_orientation = false;  ///< the filters' orientations of the last valid tick exist
  Quat previous_upper = Quat::Identity();  ///< filter orientations of the last valid tick
  Quat previous_fore = Quat::Identity();
  Quat previous_reference_upper = Quat::Identity();  ///< auto: the 6D reference filters' ones
  Quat previous_reference_fore = Quat::Identity();
  uint32_t handover_agree_ticks = 0;  ///< auto start phase: rated ticks of agreement so far
  /// auto, after the hand-over: ticks left in which the monitor trusts the 9d estimator's axes (the
  /// converged 6d ones) before its own convergence; kWindow at the hand-over, counted down on
  /// stepping ticks, 0 once it converges.
  uint32_t handover_trust_ticks = 0;
  double handover_disagreement_rad = 0.0;  ///< auto start phase: wrap(9d relative heading - delta) [rad]
};

/// The tracker for an axis window of kWindow samples. Instantiated (core/src/tracker.cpp) for
/// kWindow in {100, 250, 500, 1000}; the firmware and the tools use ElbowTracker (M = 500).
template <int kWindow>
class BasicElbowTracker {
 public:
  using AxisEstimator = JointAxisEstimator<kWindow>;

  explicit BasicElbowTracker(const TrackerParams& params = {});
  /// One tick. Never throws, never allocates, never returns NaN in a valid field.
  TrackerOutput tick(const PairedSample& sample);
  /// Re-zero: the next still pose becomes the new zero (button, SIGUSR1).
  void request_rezero();
  const TrackerSummary& summary() const { return summary_; }
  const TrackerParams& params() const { return params_; }
  /// The estimator in use: delta fixed (9d) or estimated (6d), chosen at the first sample in auto.
  const AxisEstimator& axis_estimator() const { return heading_estimated_ ? estimator_heading_ : estimator_fixed_; }
  /// The heading mode in effect (auto resolved at the first valid sample).
  HeadingMode heading_in_effect() const { return heading_in_effect_; }
  /// auto with magnetometers: still in the start phase (6d on the reference filters, before the
  /// hand-over to the magnetometers).
  bool in_start_phase() const { return start_phase_; }
  /// auto start phase: the 9d filters' relative heading minus the constraint's delta [rad].
  double handover_disagreement_rad() const { return state_.handover_disagreement_rad; }
  const OrientationFilter<double>& filter_upper() const { return filter_upper_; }
  const OrientationFilter<double>& filter_fore() const { return filter_fore_; }
  const ZeroPoseDetector& zero_pose_detector() const { return zero_pose_; }
  /// 9d and auto: the constraint's check of the magnetometers' relative heading.
  const HeadingMonitor& heading_monitor() const { return heading_monitor_; }

 private:
  void update_signs(const Vec3& flexion_raw, const Vec3& pronation_raw, Vec3& flexion_out,
                    Vec3& pronation_out);
  double quality() const;
  void update_handover(const PairedSample& sample, bool use_mag, double mag_relative_heading_rad,
                       const Quat& q_upper_mag_window, const Quat& q_fore_mag_window);

  TrackerParams params_;
  OrientationFilter<double> filter_upper_;
  OrientationFilter<double> filter_fore_;
  ZeroPoseDetector zero_pose_;
  AxisEstimator estimator_fixed_;    ///< delta = 0 (trust the magnetometers)
  AxisEstimator estimator_heading_;  ///< delta estimated from the constraint
  bool heading_estimated_ = false;   ///< which of the two steps
  bool heading_resolved_ = false;    ///< auto mode has seen its first valid sample
  /// auto with magnetometers, before the hand-over: the window, the zero pose and the angles use the
  /// 6D reference filters with the constraint's delta (exactly 6d), while the 9d filters run and
  /// fill estimator_fixed_'s window (push only) for the hand-over.
  bool start_phase_ = false;
  HeadingMode heading_in_effect_ = HeadingMode::mag_9d;
  AxisEstimator& estimator() { return heading_estimated_ ? estimator_heading_ : estimator_fixed_; }
  HeadingMonitor heading_monitor_;   ///< 9d/auto: constraint vs magnetometer heading
  OrientationFilter<double> reference_upper_;  ///< auto: 6D filter, the start phase's and the monitor's gyro reference
  OrientationFilter<double> reference_fore_;
  bool axes_held_ = false;           ///< auto, field disturbed: estimator paused, output axes frozen
  ElbowAngleDecomposer decomposer_;
  TrackerInternalState state_;
  TrackerSummary summary_;
  double carrying_alpha_ = 0.0;  ///< EMA coefficient from carrying_smoothing_s and the rate
  double axis_alpha_ = 1.0;      ///< EMA coefficient from axis_smoothing_s and the rate (1 = off)
};

extern template class BasicElbowTracker<100>;
extern template class BasicElbowTracker<250>;
extern template class BasicElbowTracker<500>;
extern template class BasicElbowTracker<1000>;

using ElbowTracker = BasicElbowTracker<kTrackerAxisWindow>;

}  // namespace elbowcal
