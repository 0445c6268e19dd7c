// HeadingMonitor: checks the magnetometers' relative heading against the joint constraint, in
// constant time per tick, and decides which one R(1<-2) takes its heading from (the auto heading mode).
//
// With 9D filters both headings refer to magnetic north, so R(1<-2) = R1^T R2 needs no correction
// while the field is clean. A local disturbance at one sensor turns that sensor's filter frame about
// the vertical; the relative orientation then needs R1^T Rz(delta) R2 with delta != 0. The monitor
// estimates delta from the same residual as the axis estimator, e = w_r . (a x R b) / |a x R b|,
// with the axes (a, b) taken from the estimator: every sample, linearised at the current estimate,
// is a measurement delta_k = delta_lin - e_k / (de_k/d delta) with weight (de_k/d delta)^2, and the
// measurements are averaged with exponential forgetting (time constant `time_constant_s`). That is
// a scalar recursive least squares: no window, a few hundred flops per tick, no heap.
//
// Detection does not use delta: while the window's axes are being fitted, they absorb a slowly
// growing heading error into a wrong axis, and delta fitted with those axes then stays small. It
// uses a gyro reference instead: each sensor also runs a 6D filter, whose heading only drifts
// (slowly, smoothly) with the gyro bias. The mag-minus-gyro relative heading h is tracked by an
// alpha-beta filter (level and drift rate, `reference_time_constant_s`); a disturbance makes h leave
// its prediction. The constraint takes over when |h - prediction| exceeds
// `switch_to_constraint_deg`; then the axes are held (the tracker pauses the window), the reference
// predicts only, and R's heading is corrected by delta - baseline (the constraint's estimate,
// relative to its clean-field level). The magnetometers take back once |h - prediction| has stayed
// below `switch_to_magnetometer_deg` for `switch_back_hold_s`. While the motion leaves delta
// unobservable (rest) delta is held and the rating says so.
#pragma once

#include <cstdint>

#include "elbowcal/types.hpp"

namespace elbowcal {

enum class HeadingSource : uint8_t {
  magnetometer,  ///< R(1<-2) = R1^T R2 from the 9D filters (delta = 0)
  constraint,    ///< R(1<-2) = R1^T Rz(delta) R2 with delta from the joint constraint
};
const char* to_string(HeadingSource s);

/// Tuning. Units in the names; defaults are the values used on 100 Hz data.
struct HeadingMonitorParams {
  double sample_rate_hz = 100.0;        ///< tick rate [Hz], default 100
  double time_constant_s = 0.5;         ///< forgetting time constant of the delta average [s], default 0.5
  /// Time constant of the gyro reference's alpha-beta tracker [s], default 10: slow against a
  /// disturbance's onset, fast against the change of the gyro-bias drift.
  double reference_time_constant_s = 10.0;
  /// Time constant of the baseline: delta's slow mean while the magnetometers are trusted [s],
  /// default 20. Small axis errors bias delta by a steady amount; a disturbance moves it away fast.
  double baseline_time_constant_s = 20.0;
  /// Mean (de/d delta)^2 over the forgetting horizon needed to call delta observable [(rad/s)^2],
  /// default 0.01 (a residual sensitivity of 0.1 rad/s per rad).
  double min_information_rad2_s2 = 0.01;
  double switch_to_constraint_deg = 2.0;   ///< |h - prediction| that hands R's heading to the constraint [deg], default 2
  double switch_to_magnetometer_deg = 1.0; ///< |h - prediction| below which the magnetometers take it back [deg], default 1
  double switch_back_hold_s = 2.0;         ///< how long it must stay below that [s], default 2
  double reference_warmup_s = 5.0;         ///< reference tracking needed before a switch [s], default 5
  /// Longest constraint episode [s], default 60. A mag-minus-gyro step that never returns (the wearer
  /// moved to a place with a different local field, a filter was reset, the data jumped) would
  /// otherwise pause the window for good: after this long the reference is re-anchored to the
  /// present relation and the magnetometers take back; the disagreement stays visible in
  /// heading_offset_deg.
  double max_constraint_s = 60.0;
  double max_step_deg = 10.0;              ///< clamp of one sample's linearised measurement around delta [deg], default 10
  double gyro_gate_rad_s = 0.1;            ///< relative rate below which a sample carries no information [rad/s], default 0.1
};

/// Mutable state (fixed size).
struct HeadingMonitorState {
  double delta_rad = 0.0;          ///< current estimate of delta [rad]
  double baseline_rad = 0.0;       ///< slow mean of delta while the magnetometers are trusted [rad]
  bool reference_started = false;
  double reference_level_rad = 0.0;     ///< alpha-beta level of h (mag-minus-gyro relative heading) [rad]
  double reference_rate_rad_per_tick = 0.0;  ///< its drift rate [rad/tick]
  double reference_innovation_rad = 0.0;     ///< h - prediction on this tick [rad]
  uint64_t reference_ticks = 0;
  uint64_t baseline_samples = 0;   ///< observable ticks in the baseline (a running mean until the EMA takes over)
  double weight_sum = 0.0;         ///< forgetting sum of (de/d delta)^2 [(rad/s)^2 * samples]
  double weighted_delta_sum = 0.0; ///< forgetting sum of weight * measurement [(rad/s)^2 * rad * samples]
  double information_rad2_s2 = 0.0;///< weight_sum normalised to a per-sample mean [(rad/s)^2]
  bool observable = false;         ///< information above the floor: delta is being updated
  double rating = 0.0;             ///< 0..1: observability of delta now (0: held)
  HeadingSource source = HeadingSource::magnetometer;
  uint32_t agree_ticks = 0;        ///< consecutive ticks with |delta| below the switch-back bound
  uint32_t constraint_ticks = 0;   ///< ticks in the present constraint episode
  bool reanchor = false;           ///< the next reference update restarts the alpha-beta tracker
  uint32_t timeouts = 0;           ///< constraint episodes ended by max_constraint_s
  uint32_t switches = 0;           ///< number of source changes so far
  uint64_t samples = 0;            ///< samples that entered the average
};

class HeadingMonitor {
 public:
  explicit HeadingMonitor(const HeadingMonitorParams& params = {});
  void reset();

  /// One tick: rates in each sensor's frame [rad/s], orientations sensor-to-earth from the 9D
  /// filters, the current unit axes (flexion in IMU1, pronation in IMU2). `axes_trusted` false
  /// (the estimator has not converged) clears delta and its information and keeps the source.
  /// Non-finite input is ignored (the state does not change).
  /// The gyro reference, once per tick before update(): h = (heading of the forearm's 9D frame
  /// relative to its 6D frame) - (the same for the upper arm) [rad]. Non-finite: ignored.
  void update_reference(double mag_minus_gyro_heading_rad);
  /// Forget the gyro reference (level, drift rate, warm-up): the next update_reference() starts it
  /// afresh. The tracker's start phase calls it while the magnetometers disagree with the
  /// constraint, so that the reference is anchored only on a field the constraint has confirmed.
  void restart_reference();
  /// Arm the switch at once: the baseline counts as established (at 0, refined from here by its
  /// running mean). The tracker calls it at auto's hand-over, where the constraint has just
  /// confirmed the magnetometers (disagreement 0), so that a disturbance right after it is caught
  /// without first waiting switch_back_hold_s for a baseline.
  void arm_baseline();

  void update(const Vec3& gyr_upper_rad_s, const Vec3& gyr_fore_rad_s, const Quat& q_upper, const Quat& q_fore,
              const Vec3& flexion_axis_upper, const Vec3& pronation_axis_fore, bool axes_trusted);

  double delta_rad() const { return state_.delta_rad; }
  double rating() const { return state_.rating; }
  bool observable() const { return state_.observable; }
  HeadingSource source() const { return state_.source; }
  /// How far delta has moved from its baseline [rad]: the magnetometers' disagreement with the constraint.
  double disagreement_rad() const { return state_.delta_rad - state_.baseline_rad; }
  /// The heading offset R(1<-2) should use now [rad]: the disagreement under the constraint, else 0.
  double applied_delta_rad() const {
    return state_.source == HeadingSource::constraint ? state_.delta_rad - state_.baseline_rad : 0.0;
  }
  const HeadingMonitorState& state() const { return state_; }
  const HeadingMonitorParams& params() const { return params_; }

 private:
  HeadingMonitorParams params_;
  HeadingMonitorState state_;
  double forget_ = 0.99;        ///< per-sample forgetting factor from time_constant_s
  double horizon_samples_ = 100.0;  ///< 1 / (1 - forget_): samples in the average's horizon
  uint32_t hold_ticks_ = 200;   ///< switch_back_hold_s in ticks
  double baseline_alpha_ = 0.0005;  ///< per-tick EMA coefficient of the baseline
  double reference_alpha_ = 0.02;   ///< alpha-beta gains of the reference (critically damped)
  double reference_beta_ = 0.0001;
  uint64_t warmup_ticks_ = 500;
  uint32_t max_constraint_ticks_ = 6000;  ///< max_constraint_s in ticks
};

}  // namespace elbowcal
