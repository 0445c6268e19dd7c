// Tracker value types (states, hold reasons, outputs, parameters); the tracker itself is in
// tracker.hpp. Split out so that components (the axis estimator) can report HoldReason without
// including the tracker.
#pragma once

#include <limits>

#include <cstdint>

#include "elbowcal/heading_monitor.hpp"
#include "elbowcal/orientation_filter.hpp"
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
  field_disturbed,  ///< auto: the magnetometer heading is disturbed; axes kept, window paused
  /// Only flexion moves: its angle is given from the single axis, pronation is not observed (empty).
  pronation_not_observed,
  /// Only pronation moves: its angle is given from the single axis, flexion is not observed (empty).
  flexion_not_observed,
};
const char* to_string(HoldReason r);

struct TrackerOutput {
  double t_s = 0.0;
  TrackerState state = TrackerState::zeroing;
  bool angles_valid = false;         ///< false: the angle fields must not be printed
  /// With angles_valid: false when only the other DoF moves (one-axis motion), so this angle is
  /// not observed and must not be printed (hold says which).
  bool flexion_observed = true;
  bool pronation_observed = true;
  double flexion_deg = 0.0;          ///< flexion(+)/extension(-) from the zero pose
  double pronation_deg = 0.0;        ///< pronation(+)/supination(-) from the zero pose
  double carrying_deg = 0.0;         ///< residual about a x b: carrying-angle deviation (quality signal)
  bool axes_valid = false;           ///< an axis estimate exists (may still be unconverged)
  Vec3 flexion_axis_upper = Vec3::UnitX();  ///< unit flexion axis in IMU1 (upper arm) frame
  Vec3 pronation_axis_fore = Vec3::UnitX(); ///< unit pronation axis in IMU2 (forearm) frame
  double quality = 0.0;              ///< 0..1, confidence in the axes and the 2-DoF fit
  bool heading_valid = false;        ///< heading_offset_deg is an estimate (every mode once started)
  /// delta: heading of IMU2's filter frame relative to IMU1's [deg]. 6d and auto's start phase:
  /// the estimator's delta between the 6D filters' frames, applied; 9d and auto after the hand-over:
  /// the constraint's disagreement with the magnetometers (HeadingMonitor), applied only while
  /// heading_source is constraint (auto).
  double heading_offset_deg = 0.0;
  double heading_rating = 0.0;       ///< 0..1, observability of delta now (0: held)
  /// Where R(1<-2)'s heading comes from on this tick: 6d always constraint, 9d always magnetometer,
  /// auto constraint in the start phase and during a disturbance.
  HeadingSource heading_source = HeadingSource::magnetometer;
  HoldReason hold = HoldReason::none;
};

/// Where R(1<-2)'s heading comes from: R(1<-2) = R1^T Rz(delta) R2 (docs/tracker.md).
enum class HeadingMode : uint8_t {
  mag_9d,     ///< filters use their magnetometers; delta = 0 (trust the field)
  imu_6d,     ///< magnetometers ignored; delta estimated from the joint constraint
  /// default. Without magnetometers (first sample): 6d. With them: starts as 6d (the constraint's
  /// delta, immune to a field disturbed at start-up), hands R(1<-2)'s heading to the 9d filters once
  /// their relative heading has agreed with delta for handover_agree_s, and from then on a
  /// HeadingMonitor hands it back to the constraint while the two disagree (a local disturbance).
  automatic,
};
const char* to_string(HeadingMode m);

struct TrackerParams {
  double sample_rate_hz = 100.0;     ///< tick rate [Hz], default 100
  ArmSide side = ArmSide::right;     ///< selects the pronation sign convention, default right
  HeadingMode heading = HeadingMode::automatic;  ///< default auto (see HeadingMode)
  /// auto with magnetometers: the monitor's tuning (its sample_rate_hz is set from sample_rate_hz).
  HeadingMonitorParams heading_monitor{};
  /// One-axis motion (a hinge, or only one DoF moving): a single axis found by SingleAxisFit gives
  /// its angle while the 2-DoF fit is degenerate. Which DoF it is comes from its angle to the
  /// vertical at the zero pose: a forearm pointing down has its long (pronation) axis near the
  /// vertical, the flexion axis is near horizontal. Pronation within this angle [deg], default 45;
  double single_axis_pronation_max_tilt_deg = 45.0;
  /// flexion beyond this one [deg], default 65; in between neither is given (ambiguous pose).
  double single_axis_flexion_min_tilt_deg = 65.0;
  /// Give one-axis angles at all; default true.
  bool enable_single_axis = true;
  /// Explicit zero-pose time [s], for recordings made without the still pose: the zero pose is
  /// taken at the first sample at or after it, from what is still around it (the still window, then
  /// refined while the rest lasts) or from that single sample. NaN (default): the first still
  /// stretch of the zero-pose hold time, found by itself.
  double zero_at_t_s = std::numeric_limits<double>::quiet_NaN();
  /// Before any zero pose, also accept a still stretch of the joint alone (the arm turning or moving
  /// as a whole, the elbow held: ZeroPoseParams::joint_only) when the segments are not resting
  /// together at that moment; its zero seeds no gyro bias. The segments' latest still stretch of
  /// 0.25 s or more gives it the gyro bias whose drift of the filters' R(1<-2) it allows
  /// (ZeroPoseDetector::set_gyro_bias_estimate). Default true.
  bool zero_pose_joint_still = true;
  /// The still zero pose before the motion starts (not the joint-only one, not a re-zero): turn its
  /// R(1<-2) by the least rotation that makes it carry IMU2's mean accelerometer direction onto
  /// IMU1's, so that its inclination is gravity's, not the filters' (which integrate the gyro bias
  /// until the zero pose seeds it). Default true.
  bool zero_pose_gravity_aligned = true;
  /// Flexion sign: decided at convergence from the mean raw flexion since the zero pose; needs at
  /// least this mean excursion to trust it [deg], default 5 (otherwise the estimator's sign stays).
  double flexion_sign_min_mean_deg = 5.0;
  /// |b . forearm gravity direction| at the zero pose needed to sign b as proximal [1], default 0.3
  /// (forearm at least ~17 deg below or above horizontal).
  double pronation_sign_min_dot = 0.3;
  /// Quality: axis std-dev at which the axis term reaches 0 [deg], default 3.
  double quality_axis_std_zero_deg = 3.0;
  /// Quality: smoothed |carrying| at which the 2-DoF-fit term reaches 0 [deg], default 15.
  double quality_carrying_zero_deg = 15.0;
  /// Quality: residual ratio (RMS e / RMS |w_r|) at which the fit term reaches 0 [1], default 0.5.
  double quality_residual_ratio_zero = 0.5;
  /// Time constant of the smoothed |carrying| used by the quality [s], default 2.
  double carrying_smoothing_s = 2.0;
  /// Once tracking, the output axes are the estimator's axes low-passed on the sphere with this time
  /// constant [s], default 5: the window estimate wanders by about a degree with the orientation
  /// filters' correlated errors, and averaging over more than one window (M = 5 s) halves that.
  /// 0 disables the smoothing.
  double axis_smoothing_s = 5.0;
  /// Above twice this rate the axis window takes one (averaged) sample per floor(rate / this) ticks
  /// and steps on those, so that its M samples span M / 100 s to M / 200 s whatever the rate [Hz],
  /// default 100 (125 Hz: every sample; 200 Hz: pairs; 400 Hz: groups of 4). WindowDecimator.
  double axis_window_rate_hz = 100.0;
  /// Soft tissue: once the sensors wobble on their segments, the axis window's gyro rates are
  /// low-passed (a linear-phase FIR, WindowLowPass) with this cutoff [Hz], default 5.5; 0: never.
  double window_low_pass_hz = 5.5;
  /// The low-pass's span [s], default 0.5: once engaged, the window lags by half of it.
  double window_low_pass_span_s = 0.5;
  /// It engages when the gyro power above the cutoff exceeds this share of all of it (moving
  /// samples, both IMUs) [1], default 0.05 (rigid mounts: 0.01-2 %, foam and skin 10-22 %); 0:
  /// engaged from the start.
  double window_wobble_share = 0.05;
  /// Averaging time of that share [s], default 4; the decision needs half of it of motion.
  double window_wobble_time_s = 4.0;
  /// Heading estimated (6d, auto): the zero pose, averaged before delta was observable, takes the
  /// current delta until this long after convergence, then keeps it [s], default 10. Later changes
  /// of delta are drift of the filters' headings, which the zero must not follow.
  double heading_zero_lock_s = 10.0;
  /// Flexion sign: motion it is decided on before tracking starts [s], default 1. Fixed heading (9d):
  /// raw flexion samples taken while the axes are trustworthy. Heading estimated (6d, auto's start
  /// phase): every tick since the motion started, turned by the delta of the moment the sign is
  /// decided (delta is often unrated during the first seconds of motion).
  double flexion_sign_min_s = 1.0;
  /// Heading estimated: delta rating needed when the sign is decided [1], default 0.3.
  double flexion_sign_min_heading_rating = 0.3;
  /// auto, start phase: |(9d relative heading) - delta| below which the magnetometers agree with the
  /// constraint [deg], default 2.
  double handover_agree_deg = 2.0;
  /// auto, start phase: how long they must agree, counted on ticks where delta is rated, before R's
  /// heading is handed to the magnetometers [s], default 5. A rated disagreement restarts the count.
  double handover_agree_s = 5.0;
  /// auto, start phase: delta rating for a tick to count towards (or against) the agreement [1], default 0.5.
  double handover_min_rating = 0.5;
  /// auto, start phase: agreement in a row that corroborates delta, so that the window converges on
  /// fewer moving samples (the first angle about 2 s earlier) [s], default 0.5 (RelativeHeadingParams).
  double corroborate_agree_s = 0.5;
  /// The four orientation filters' parameters (default: OrientationFilterParams' defaults).
  OrientationFilterParams filter{};
};

}  // namespace elbowcal
