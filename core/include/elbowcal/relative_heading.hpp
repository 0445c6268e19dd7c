// RelativeHeading: where the heading of R(1<-2) = R1^T Rz(delta) R2 comes from (docs/heading.md).
//
// It owns the four orientation filters (the two the tracker reads, 9D or 6D by the mode, and auto's
// two 6D reference filters), the choice between 6d, 9d and auto, auto's start phase and hand-over,
// and the HeadingMonitor with its choice between the magnetometers and the constraint. It does not
// own the axis windows: the tracker steps them and hands back what the heading needs (AxisFit);
// where a window must be filled or restarted for the hand-over, the result says so.
//
// Per valid tick, in this order:
//   update(sample)            the filters; what the window sees (window_sample, window_paused)
//   -- the tracker pushes window_sample into its stepping window and steps it --
//   relative_orientation(..)  R(1<-2) with its heading, source and rating; the monitor's update
//   -- zero pose, angles, state --
//   update_handover(..)       auto's start phase: the agreement count and the hand-over
// No heap, no exceptions, no I/O.
#pragma once

#include <cstdint>

#include "elbowcal/heading_monitor.hpp"
#include "elbowcal/orientation_filter.hpp"
#include "elbowcal/tracker_types.hpp"
#include "elbowcal/types.hpp"

namespace elbowcal {

/// Tuning. The tracker fills it from TrackerParams (same names and defaults there).
struct RelativeHeadingParams {
  double sample_rate_hz = 100.0;                 ///< tick rate [Hz], default 100
  HeadingMode mode = HeadingMode::automatic;     ///< default auto (see HeadingMode)
  OrientationFilterParams filter{};              ///< all four filters, default OrientationFilterParams'
  HeadingMonitorParams monitor{};                ///< its sample_rate_hz is replaced by sample_rate_hz
  double handover_agree_deg = 2.0;   ///< |h - delta| below which the magnetometers agree [deg], default 2
  double handover_agree_s = 5.0;     ///< agreement, on rated ticks, needed for the hand-over [s], default 5
  double handover_min_rating = 0.5;  ///< delta rating for a tick to count for or against it [1], default 0.5
  /// After the hand-over the monitor trusts the magnetometer window's axes (the converged 6d ones)
  /// for at most this many of its stepping ticks before that window converges [ticks], default 500
  /// (the tracker passes its window length M).
  uint32_t handover_trust_ticks = 500;
  /// auto's start phase: the magnetometers corroborate the constraint's delta once they agree with
  /// it (within handover_agree_deg, on ticks rated handover_min_rating) for this long in a row [s],
  /// default 0.5; the window may then converge on fewer moving samples
  /// (JointAxisEstimatorParams::heading_corroborated_min_moving_samples).
  double corroborate_agree_s = 0.5;
};

/// What the heading needs from the stepping axis window after its step.
struct AxisFit {
  bool has_estimate = false;
  bool converged = false;
  Vec3 flexion_axis_upper = Vec3::UnitX();   ///< unit, IMU1, unsmoothed estimator axis
  Vec3 pronation_axis_fore = Vec3::UnitX();  ///< unit, IMU2, unsmoothed estimator axis
  double heading_offset_rad = 0.0;  ///< windows that estimate delta: its output estimate [rad]; else 0
  double heading_rating = 0.0;      ///< windows that estimate delta: its rating [1] (may be NaN); else 0
  double heading_window_rad = 0.0;  ///< windows that estimate delta: the unsmoothed window delta [rad]; else 0
};

/// One sample for an axis window: the rates the filters integrated and the orientations at the
/// midpoint of the filter steps that applied them (docs/tracker.md).
struct WindowSample {
  Vec3 gyr_upper_rad_s = Vec3::Zero();  ///< IMU1 gyro less its filter's bias estimate [rad/s]
  Vec3 gyr_fore_rad_s = Vec3::Zero();   ///< IMU2 gyro less its filter's bias estimate [rad/s]
  Quat q_upper = Quat::Identity();      ///< IMU1 sensor-to-earth at the step midpoint
  Quat q_fore = Quat::Identity();       ///< IMU2 sensor-to-earth at the step midpoint
};

/// R(1<-2) for the zero pose, the angles and the output, with where its heading came from.
struct RelativeOrientation {
  Mat3 upper_from_fore = Mat3::Identity();  ///< R(1<-2) with the heading applied
  /// delta comes from the stepping window (6d, auto's start phase); the zero pose then takes it.
  bool heading_estimated = false;
  double delta_rad = 0.0;  ///< the stepping window's delta when heading_estimated, else 0 [rad]
  HeadingSource source = HeadingSource::magnetometer;
  bool heading_valid = false;       ///< heading_offset_deg is an estimate
  double heading_offset_deg = 0.0;  ///< as TrackerOutput::heading_offset_deg [deg]
  double heading_rating = 0.0;      ///< 0..1, observability of delta now
};

/// What update_handover asks of the tracker's axis windows.
struct HandoverStep {
  /// Push magnetometer_window_sample() into the fixed-delta window (no step): the field agrees.
  bool fill_magnetometer_window = false;
  /// Handed over: start the fixed-delta window from the constraint's axes and lock the zero pose.
  bool handed_over = false;
};

/// Mutable state beyond the filters' and the monitor's own (fixed size).
struct RelativeHeadingState {
  bool resolved = false;   ///< auto has seen its first valid sample (always true in 6d and 9d)
  HeadingMode in_effect = HeadingMode::automatic;  ///< auto resolved to imu_6d without magnetometers
  bool heading_estimated = false;  ///< the stepping window fits delta (6d, auto's start phase)
  /// auto with magnetometers, before the hand-over: the window, the zero pose and the angles use
  /// the 6D reference filters with the constraint's delta (exactly 6d), the 9D filters run alongside.
  bool start_phase = false;
  bool use_mag = false;            ///< this tick the main filters took the magnetometers
  bool window_paused = false;      ///< auto, field disturbed: the window pauses, the output axes freeze
  bool constraint_heading = false; ///< this tick R's heading is the monitor's delta (auto, disturbed)
  double applied_delta_rad = 0.0;  ///< the monitor's delta applied this tick [rad] (constraint_heading)
  bool have_previous = false;      ///< the filters' orientations of the last valid tick exist
  Quat previous_upper = Quat::Identity();            ///< main filters, last valid tick
  Quat previous_fore = Quat::Identity();
  Quat previous_reference_upper = Quat::Identity();  ///< auto: the 6D reference filters, last valid tick
  Quat previous_reference_fore = Quat::Identity();
  Quat q_upper = Quat::Identity();  ///< this tick, the filters R uses (start phase: reference)
  Quat q_fore = Quat::Identity();
  Quat q_upper_from_fore = Quat::Identity();  ///< q_upper^-1 q_fore, delta = 0
  double mag_relative_heading_rad = 0.0;  ///< auto: h, the 9D frames' relative heading against the 6D ones [rad]
  uint32_t handover_agree_ticks = 0;      ///< start phase: rated ticks of agreement so far
  uint32_t corroborate_ticks = 0;         ///< start phase: consecutive rated ticks of agreement, any state
  bool heading_corroborated = false;      ///< start phase: corroborate_ticks reached corroborate_agree_s
  uint32_t handover_trust_ticks = 0;      ///< after the hand-over: see RelativeHeadingParams
  double handover_disagreement_rad = 0.0; ///< start phase: wrap(h - delta) [rad]
  bool handed_over = false;
  double handover_t_s = 0.0;              ///< when it did [s]
};

class RelativeHeading {
 public:
  explicit RelativeHeading(const RelativeHeadingParams& params = {});

  /// The filters (9D when the mode uses magnetometers and both IMUs carry them), auto's resolution
  /// at its first call and its reference filters, this tick's orientations and window samples.
  /// `sample` must be finite (the tracker rejects the others before).
  void update(const PairedSample& sample);
  /// A still pose's mean gyro per IMU [rad/s] becomes the bias of every filter that is not resting
  /// (a resting filter estimates its own, more finely). Without it, after a rest too short for the
  /// filters' rest detector, the vertical bias component stays unobserved in 6D and the relative
  /// heading drifts.
  void seed_gyro_bias(const Vec3& upper_rad_s, const Vec3& fore_rad_s);
  /// For the stepping window: the samples of the filters R uses.
  const WindowSample& window_sample() const { return window_; }
  /// For the fixed-delta window during the start phase: the 9D filters' samples.
  const WindowSample& magnetometer_window_sample() const { return magnetometer_window_; }
  /// The window must not step this tick (auto: the constraint holds the heading; axes frozen).
  bool window_paused() const { return state_.window_paused; }
  /// R(1<-2) with delta = 0 from the filters R uses: the zero-pose detector's input.
  const Quat& upper_from_fore_unturned() const { return state_.q_upper_from_fore; }
  /// The upper-arm orientation R uses (earth <- IMU1, the vertical its z).
  const Quat& upper_orientation() const { return state_.q_upper; }

  /// After the window's step: the monitor's update (9d, auto after the hand-over) and R(1<-2) with
  /// its heading. `fit` is the stepping window's.
  RelativeOrientation relative_orientation(const PairedSample& sample, const AxisFit& fit);

  /// auto's start phase, last in the tick: counts the agreement of the magnetometers with the
  /// constraint's delta (`fit`, the constraint window's, after its step) while `tracking`, and hands
  /// R's heading over after handover_agree_s of it. No-op outside the start phase.
  HandoverStep update_handover(double t_s, bool tracking, const AxisFit& fit);

  /// auto's start phase: the magnetometers have agreed with the constraint's delta for
  /// corroborate_agree_s in a row, up to the last tick (any tracker state). False elsewhere.
  bool heading_corroborated() const { return state_.heading_corroborated; }
  /// The stepping window fits delta (6d, auto's start phase); else the fixed-delta one steps.
  bool heading_estimated() const { return state_.heading_estimated; }
  /// Where R's heading came from on the last tick (a skipped sample reports this).
  HeadingSource source_for_skipped_sample() const {
    return state_.heading_estimated ? HeadingSource::constraint : HeadingSource::magnetometer;
  }
  HeadingMode in_effect() const { return state_.in_effect; }
  bool in_start_phase() const { return state_.start_phase; }
  const OrientationFilter<double>& filter_upper() const { return filter_upper_; }
  const OrientationFilter<double>& filter_fore() const { return filter_fore_; }
  const OrientationFilter<double>& reference_upper() const { return reference_upper_; }
  const OrientationFilter<double>& reference_fore() const { return reference_fore_; }
  const HeadingMonitor& monitor() const { return monitor_; }
  const RelativeHeadingState& state() const { return state_; }
  const RelativeHeadingParams& params() const { return params_; }

 private:
  void update_filters(const PairedSample& sample);
  void update_window_samples(const PairedSample& sample);
  void update_monitor(const PairedSample& sample, const AxisFit& fit);
  void update_corroboration(const AxisFit& fit, bool judged, bool agrees);

  RelativeHeadingParams params_;
  double sample_period_s_ = 0.01;  ///< 1 / sample_rate_hz [s]
  OrientationFilter<double> filter_upper_;     ///< 9D or 6D by the mode: R after the start phase
  OrientationFilter<double> filter_fore_;
  OrientationFilter<double> reference_upper_;  ///< auto: 6D, the start phase's R and the monitor's gyro reference
  OrientationFilter<double> reference_fore_;
  HeadingMonitor monitor_;                     ///< 9d and auto: constraint vs magnetometer heading
  WindowSample window_;
  WindowSample magnetometer_window_;
  RelativeHeadingState state_;
};

}  // namespace elbowcal
