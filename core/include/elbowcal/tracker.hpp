// ElbowTracker: the one object the firmware and the host tools drive. One paired sample per tick in,
// angles + axes + state + quality out. Each tick is one pipeline: the filters and the relative
// heading (RelativeHeading: which filters, which heading, docs/heading.md) -> the axis window and
// its step -> the zero pose -> the angles -> the state and the quality. Owns the RelativeHeading,
// the two axis windows (delta fixed, delta estimated), the zero-pose detector and the angle
// decomposition. No heap after construction, no exceptions, no I/O. Sign conventions:
// docs/angles.md; the state machine: docs/tracker.md.
#pragma once

#include <cstdint>

#include "elbowcal/elbow_angles.hpp"
#include "elbowcal/heading_monitor.hpp"
#include "elbowcal/joint_axis_estimator.hpp"
#include "elbowcal/orientation_filter.hpp"
#include "elbowcal/relative_heading.hpp"
#include "elbowcal/single_axis_fit.hpp"
#include "elbowcal/tracker_types.hpp"
#include "elbowcal/types.hpp"
#include "elbowcal/window_decimator.hpp"
#include "elbowcal/window_low_pass.hpp"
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
  bool zero_pose_joint_still = false;///< the zero pose came from a stretch in which only the joint was still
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
  bool window_low_pass_engaged = false;    ///< the sensors wobble: the axis window is low-passed
  double window_low_pass_engaged_t_s = 0.0;///< since when
  double window_high_frequency_share = 0.0;///< the gyro power above the low-pass cutoff, share of all [1]
};

/// Mutable tracker state beyond the components' own (fixed size).
/// One-axis output: which DoF the single axis is and its sign, decided at its first convergence.
struct SingleAxisOutputState {
  bool decided = false;       ///< kind and sign are locked
  bool is_pronation = false;  ///< the axis is the forearm's long axis (near vertical at the zero pose)
  double sign = 1.0;          ///< applied to the fit's axis [1]
  double angle_sum_rad = 0.0; ///< sum of the angle with the fit's own sign since motion (sign decision)
  uint64_t angle_count = 0;
};

struct TrackerInternalState {
  TrackerState state = TrackerState::zeroing;
  bool have_axis_reference = false;
  Vec3 flexion_reference = Vec3::UnitX();    ///< last output flexion axis (sign continuity)
  Vec3 pronation_reference = Vec3::UnitX();  ///< last output pronation axis (sign continuity)
  double flexion_sum_rad = 0.0;      ///< fixed heading: sum of raw flexion since the zero pose (sign decision)
  uint64_t flexion_count = 0;
  /// Heading estimated: R(1<-2) = Rot(g, delta) U since the motion started, summed as U, g g^T U and
  /// [g]x U (g the vertical in IMU1), so that the sign decision can take all of it with the delta
  /// known when it is made (delta is not rated during the first seconds of some motions).
  Mat3 sign_unturned_sum = Mat3::Zero();
  Mat3 sign_vertical_sum = Mat3::Zero();
  Mat3 sign_cross_sum = Mat3::Zero();
  uint64_t sign_rotation_count = 0;
  bool flexion_sign_locked = false;
  double flexion_sign = 1.0;         ///< +1 or -1 applied to the estimator-continuous axis
  bool pronation_sign_locked = false;
  double pronation_sign = 1.0;       ///< +1 or -1 making b proximal
  double carrying_abs_smoothed_rad = 0.0;
  bool zero_pose_valid = false;
  bool zero_at_requested = false;  ///< TrackerParams::zero_at_t_s has been reached
  bool zero_from_joint = false;    ///< the zero in use came from the joint-still detector
  /// The segments' latest still run's mean gyros (ZeroPoseDetector::gyro_bias_candidate), seeded
  /// into the filters by a joint-still zero, which has no bias of its own [rad/s].
  bool segments_bias_valid = false;
  Vec3 segments_bias_upper_rad_s = Vec3::Zero();
  Vec3 segments_bias_fore_rad_s = Vec3::Zero();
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
  /// The window in use: delta fixed (9d) or estimated (6d), chosen by the relative heading.
  const AxisEstimator& axis_estimator() const {
    return heading_.heading_estimated() ? estimator_heading_ : estimator_fixed_;
  }
  /// The heading mode in effect (auto resolved at the first valid sample).
  HeadingMode heading_in_effect() const { return heading_.in_effect(); }
  /// auto with magnetometers: still in the start phase (6d on the reference filters, before the
  /// hand-over to the magnetometers).
  bool in_start_phase() const { return heading_.in_start_phase(); }
  /// auto start phase: the 9d filters' relative heading minus the constraint's delta [rad].
  double handover_disagreement_rad() const { return heading_.state().handover_disagreement_rad; }
  const OrientationFilter<double>& filter_upper() const { return heading_.filter_upper(); }
  const OrientationFilter<double>& filter_fore() const { return heading_.filter_fore(); }
  const ZeroPoseDetector& zero_pose_detector() const { return zero_pose_; }
  /// 9d and auto: the constraint's check of the magnetometers' relative heading.
  const HeadingMonitor& heading_monitor() const { return heading_.monitor(); }
  const RelativeHeading& relative_heading() const { return heading_; }
  const SingleAxisFit& single_axis_fit() const { return single_axis_; }

 private:
  /// The window that steps: the one the relative heading chose (axis_estimator(), mutable).
  AxisEstimator& stepping_window() { return heading_.heading_estimated() ? estimator_heading_ : estimator_fixed_; }
  // The pipeline's stages, in the tick's order.
  TrackerOutput skip_bad_sample(TrackerOutput out);
  HoldReason step_axis_window(double t_s);
  /// Soft tissue: records (and spreads to auto's other window) the low-pass's engagement.
  void note_wobble(double t_s);
  AxisFit axis_fit() const;
  void update_zero_pose(const PairedSample& sample, const RelativeOrientation& relative);
  void apply_heading_to_zero_pose(double t_s, const RelativeOrientation& relative);
  StillCheck update_joint_zero_pose(const PairedSample& sample, const ZeroPoseStatus& segments);
  void take_zero_pose(const ZeroPose& zero, ZeroPoseEvent event, double t_s);
  void update_output_axes(TrackerOutput& out);
  bool decompose_angles(const RelativeOrientation& relative, const TrackerOutput& out, ElbowAngles& angles);
  void accumulate_sign_rotation(const RelativeOrientation& relative);
  bool flexion_sign_ready(const RelativeOrientation& relative) const;
  double mean_flexion_for_sign_rad(const RelativeOrientation& relative, const TrackerOutput& out) const;
  void update_state(double t_s, const RelativeOrientation& relative, TrackerOutput& out, ElbowAngles& angles);
  void write_angles(bool angles_ok, const ElbowAngles& angles, TrackerOutput& out);
  void hand_over_heading(double t_s, const AxisFit& fit);
  void fit_single_axis(const RelativeOrientation& relative);
  void write_single_axis_angle(TrackerOutput& out);
  bool decide_single_axis_kind(const Mat3& upper_from_fore_now);
  // Helpers.
  void update_signs(const Vec3& flexion_raw, const Vec3& pronation_raw, Vec3& flexion_out,
                    Vec3& pronation_out);
  double quality() const;

  TrackerParams params_;
  RelativeHeading heading_;          ///< the filters and R(1<-2)'s heading (6d, 9d, auto)
  ZeroPoseDetector zero_pose_;
  ZeroPoseDetector joint_zero_pose_;  ///< joint-only stillness, until the first zero pose
  AxisEstimator estimator_fixed_;    ///< delta = 0 (trust the magnetometers)
  AxisEstimator estimator_heading_;  ///< delta estimated from the constraint
  SingleAxisFit single_axis_;        ///< one-axis motion: the axis the 2-DoF fit cannot give
  WindowDecimator stepping_decimator_;       ///< the stepping window's samples (high rates: averaged groups)
  WindowDecimator magnetometer_decimator_;   ///< auto's magnetometer-window fill, the same way
  WindowLowPass stepping_low_pass_;          ///< the stepping window's rates, after the decimator
  WindowLowPass magnetometer_low_pass_;      ///< auto's magnetometer-window fill, the same way
  HoldReason last_window_hold_ = HoldReason::window_filling;  ///< between a group's steps
  SingleAxisOutputState single_axis_out_;
  ElbowAngleDecomposer decomposer_;
  TrackerInternalState state_;
  TrackerSummary summary_;
  double carrying_alpha_ = 0.0;  ///< EMA coefficient from carrying_smoothing_s and the rate
  double axis_alpha_ = 1.0;      ///< EMA coefficient from axis_smoothing_s and the rate (1 = off)
  double single_axis_pronation_cos_ = 1.0;  ///< cos(single_axis_pronation_max_tilt_deg) [1]
  double single_axis_flexion_cos_ = 0.0;    ///< cos(single_axis_flexion_min_tilt_deg) [1]
};

extern template class BasicElbowTracker<100>;
extern template class BasicElbowTracker<250>;
extern template class BasicElbowTracker<500>;
extern template class BasicElbowTracker<1000>;

using ElbowTracker = BasicElbowTracker<kTrackerAxisWindow>;

}  // namespace elbowcal
