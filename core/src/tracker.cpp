#include "elbowcal/tracker.hpp"

#include <algorithm>
#include <cmath>

#include <Eigen/SVD>

#include "elbowcal/portable_math.hpp"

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
    case HoldReason::field_disturbed: return "field_disturbed";
    case HoldReason::pronation_not_observed: return "pronation_not_observed";
    case HoldReason::flexion_not_observed: return "flexion_not_observed";
  }
  return "?";
}

const char* to_string(HeadingMode m) {
  switch (m) {
    case HeadingMode::mag_9d: return "9d";
    case HeadingMode::imu_6d: return "6d";
    case HeadingMode::automatic: return "auto";
  }
  return "?";
}

namespace {

double clamp01(double x) { return std::clamp(x, 0.0, 1.0); }

// The least rotation C with C (R up_fore) = up_upper, applied: C R. Rodrigues without trig,
// C = I + K + K^2 / (1 + c), K = [v x w]x, c = v . w. Left as it is when the two directions are
// more than 60 deg apart (then the filters, not a small drift, disagree with the accelerometers).
Mat3 gravity_aligned(const Mat3& upper_from_fore, const Vec3& up_upper, const Vec3& up_fore) {
  const Vec3 v = upper_from_fore * up_fore;
  const Vec3 k = v.cross(up_upper);
  const double c = v.dot(up_upper);
  if (!(c > 0.5)) return upper_from_fore;
  Mat3 kx;
  kx << 0.0, -k(2), k(1), k(2), 0.0, -k(0), -k(1), k(0), 0.0;
  const Mat3 turn = Mat3::Identity() + kx + (kx * kx) / (1.0 + c);
  return turn * upper_from_fore;
}

double sample_period_s(const TrackerParams& p) {
  return (std::isfinite(p.sample_rate_hz) && p.sample_rate_hz > 1.0) ? 1.0 / p.sample_rate_hz : 0.01;
}

ZeroPoseParams zero_pose_params(const TrackerParams& p) {
  ZeroPoseParams z;
  z.sample_rate_hz = 1.0 / sample_period_s(p);
  z.automatic_capture = !std::isfinite(p.zero_at_t_s);
  return z;
}

ZeroPoseParams joint_zero_pose_params(const TrackerParams& p) {
  ZeroPoseParams z = zero_pose_params(p);
  z.joint_only = true;
  return z;
}

int window_decimation(const TrackerParams& p) {
  return window_decimation_for(1.0 / sample_period_s(p), p.axis_window_rate_hz);
}

RelativeHeadingParams relative_heading_params(const TrackerParams& p, int window_samples) {
  RelativeHeadingParams h;
  h.sample_rate_hz = p.sample_rate_hz;
  h.mode = p.heading;
  h.filter = p.filter;
  h.monitor = p.heading_monitor;
  h.handover_agree_deg = p.handover_agree_deg;
  h.handover_agree_s = p.handover_agree_s;
  h.handover_min_rating = p.handover_min_rating;
  h.corroborate_agree_s = p.corroborate_agree_s;
  h.handover_trust_ticks = static_cast<uint32_t>(window_samples * window_decimation(p));  // ticks
  return h;
}

JointAxisEstimatorParams axis_params(const TrackerParams& p, AxisHeadingMode mode) {
  JointAxisEstimatorParams a;
  a.heading_mode = mode;
  // The window's own rate: one (averaged) sample and one step per group of ticks (WindowDecimator).
  a.sample_rate_hz = (1.0 / sample_period_s(p)) / window_decimation(p);
  // The estimator's defaults are in samples and steps (one step per window sample) for 100 Hz; scale
  // every time-like one to the rate, so that each spans the same seconds at any rate
  // (docs/axis-estimator.md).
  const double scale = a.sample_rate_hz / 100.0;
  auto scaled = [scale](int samples_at_100_hz, int at_least) {
    return std::max(at_least, static_cast<int>(std::lround(samples_at_100_hz * scale)));
  };
  a.min_samples = scaled(a.min_samples, 10);
  a.rest_hold_samples = scaled(a.rest_hold_samples, 3);
  a.min_moving_samples = scaled(a.min_moving_samples, 5);
  a.heading_converge_min_moving_samples = scaled(a.heading_converge_min_moving_samples, 10);
  a.heading_corroborated_min_moving_samples = scaled(a.heading_corroborated_min_moving_samples, 10);
  a.converged_hold_steps = scaled(a.converged_hold_steps, 5);
  a.restart_after_steps = scaled(a.restart_after_steps, 100);
  a.restart_bad_fit_after_steps = scaled(a.restart_bad_fit_after_steps, 50);
  a.restart_after_degenerate_ticks = scaled(a.restart_after_degenerate_ticks, 20);
  a.information_reference_steps = scaled(a.information_reference_steps, 100);
  // The formal std-devs fall as 1/sqrt(window samples): the gate means the same certainty at any
  // rate when it is the std-dev the window's seconds of motion would give at 100 Hz.
  a.converged_std_deg /= std::sqrt(scale);
  return a;
}

/// The stepping window's low-pass decides when to engage; auto's magnetometer window follows it.
WindowLowPassParams window_low_pass_params(const TrackerParams& p, bool decides) {
  WindowLowPassParams w;
  w.window_rate_hz = (1.0 / sample_period_s(p)) / window_decimation(p);
  w.cutoff_hz = p.window_low_pass_hz;
  w.span_s = p.window_low_pass_span_s;
  // Engaged from the start (share <= 0) applies to both; else only the stepping one measures.
  const bool from_start = !(p.window_wobble_share > 0.0);
  w.engage_share = from_start || decides ? p.window_wobble_share : std::numeric_limits<double>::infinity();
  w.share_time_s = p.window_wobble_time_s;
  return w;
}

SingleAxisFitParams single_axis_params(const TrackerParams& p) {
  SingleAxisFitParams a;
  a.sample_rate_hz = 1.0 / sample_period_s(p);
  return a;
}

}  // namespace

template <int kWindow>
BasicElbowTracker<kWindow>::BasicElbowTracker(const TrackerParams& params)
    : params_(params),
      heading_(relative_heading_params(params, kWindow)),
      zero_pose_(zero_pose_params(params)),
      joint_zero_pose_(joint_zero_pose_params(params)),
      estimator_fixed_(axis_params(params, AxisHeadingMode::fixed)),
      estimator_heading_(axis_params(params, AxisHeadingMode::estimated)),
      single_axis_(single_axis_params(params)),
      stepping_decimator_(window_decimation(params)),
      magnetometer_decimator_(window_decimation(params)),
      stepping_low_pass_(window_low_pass_params(params, true)),
      magnetometer_low_pass_(window_low_pass_params(params, false)) {
  const double tau = params_.carrying_smoothing_s > 0.0 ? params_.carrying_smoothing_s : 2.0;
  carrying_alpha_ = std::clamp(sample_period_s(params_) / tau, 0.0, 1.0);
  axis_alpha_ = params_.axis_smoothing_s > 0.0
                    ? std::clamp(sample_period_s(params_) / params_.axis_smoothing_s, 0.0, 1.0)
                    : 1.0;
  double unused_sin = 0.0;
  portable_sincos(params_.single_axis_pronation_max_tilt_deg * kRadPerDeg, unused_sin, single_axis_pronation_cos_);
  portable_sincos(params_.single_axis_flexion_min_tilt_deg * kRadPerDeg, unused_sin, single_axis_flexion_cos_);
}

template <int kWindow>
void BasicElbowTracker<kWindow>::request_rezero() {
  zero_pose_.request_rezero();
  state_.zero_from_joint = false;  // the re-zero is the segments' rest: their detector's next capture
}

template <int kWindow>
void BasicElbowTracker<kWindow>::update_signs(const Vec3& flexion_raw, const Vec3& pronation_raw, Vec3& flexion_out,
                                Vec3& pronation_out) {
  // The cost cannot tell a from -a: keep the sign continuous from tick to tick first, then apply the
  // anatomical signs (locked at convergence).
  Vec3 a = flexion_raw;
  Vec3 b = pronation_raw;
  if (state_.have_axis_reference) {
    if (a.dot(state_.flexion_reference) < 0.0) a = -a;
    if (b.dot(state_.pronation_reference) < 0.0) b = -b;
  }
  state_.flexion_reference = a;
  state_.pronation_reference = b;
  state_.have_axis_reference = true;
  if (state_.state == TrackerState::tracking && heading_.window_paused() && state_.smoothing_started) {
    // auto, field disturbed: the estimator is paused; the output axes stay where they were.
    a = state_.flexion_smoothed;
    b = state_.pronation_smoothed;
  } else if (state_.state == TrackerState::tracking) {
    // Low-pass on the sphere (normalised EMA): no trigonometry, stays unit. Bias-corrected: the
    // gain alpha / (1 - (1 - alpha)^k) makes it the mean of the estimates since tracking started
    // while that is shorter than the time constant, instead of weighting the first estimate as
    // if it had held for all time.
    if (!state_.smoothing_started) {
      state_.flexion_smoothed = a;
      state_.pronation_smoothed = b;
      state_.smoothing_started = true;
      state_.smoothing_weight = 0.0;
    }
    state_.smoothing_weight = state_.smoothing_weight * (1.0 - axis_alpha_) + axis_alpha_;
    const double gain =
        state_.smoothing_weight > 0.0 ? std::min(1.0, axis_alpha_ / state_.smoothing_weight) : 1.0;
    state_.flexion_smoothed = (state_.flexion_smoothed + gain * (a - state_.flexion_smoothed)).normalized();
    state_.pronation_smoothed = (state_.pronation_smoothed + gain * (b - state_.pronation_smoothed)).normalized();
    a = state_.flexion_smoothed;
    b = state_.pronation_smoothed;
  }

  if (!state_.pronation_sign_locked && state_.zero_pose_valid) {
    // b points proximally: up along the hanging forearm, i.e. along the zero pose's specific force.
    const double dot = b.dot(state_.zero_acc_dir_fore);
    if (std::abs(dot) >= params_.pronation_sign_min_dot) {
      state_.pronation_sign = dot > 0.0 ? 1.0 : -1.0;
      summary_.pronation_sign_from_gravity = true;
    } else {
      state_.pronation_sign = 1.0;
      summary_.pronation_sign_from_gravity = false;
    }
  }
  flexion_out = state_.flexion_sign * a;
  pronation_out = state_.pronation_sign * b;
}

template <int kWindow>
double BasicElbowTracker<kWindow>::quality() const {
  const double axis_std_deg =
      std::max(axis_estimator().flexion_axis_std_deg(), axis_estimator().pronation_axis_std_deg());
  const double axis_term =
      std::isfinite(axis_std_deg) ? clamp01(1.0 - axis_std_deg / params_.quality_axis_std_zero_deg) : 0.0;
  const double ratio = axis_estimator().residual_ratio();
  const double residual_term =
      std::isfinite(ratio) ? clamp01(1.0 - ratio / params_.quality_residual_ratio_zero) : 0.0;
  const double carrying_term = clamp01(1.0 - state_.carrying_abs_smoothed_rad * kDegPerRad /
                                                 params_.quality_carrying_zero_deg);
  return axis_term * residual_term * carrying_term;
}

template <int kWindow>
TrackerOutput BasicElbowTracker<kWindow>::tick(const PairedSample& sample) {
  ++summary_.ticks;
  TrackerOutput out;
  out.t_s = std::isfinite(sample.t_s) ? sample.t_s : 0.0;
  out.state = state_.state;
  if (!std::isfinite(sample.t_s) || !is_finite(sample.upper) || !is_finite(sample.fore)) {
    return skip_bad_sample(out);
  }

  // Filters and what the window sees: the relative heading's choice of filters and heading.
  heading_.update(sample);
  // Window and axis step (paused while the constraint holds the heading in auto).
  out.hold = step_axis_window(sample.t_s);
  // R(1<-2) with its heading, from the window's delta (6d) or the monitor (9d, auto).
  const AxisFit fit = axis_fit();
  const RelativeOrientation relative = heading_.relative_orientation(sample, fit);
  out.heading_valid = relative.heading_valid;
  out.heading_offset_deg = relative.heading_offset_deg;
  out.heading_rating = relative.heading_rating;
  out.heading_source = relative.source;
  if (!relative.heading_estimated) summary_.heading_source_switches = heading_.monitor().state().switches;
  if (out.heading_source == HeadingSource::constraint) ++summary_.constraint_heading_ticks;
  // One-axis motion: the single axis the degenerate 2-DoF fit cannot give.
  fit_single_axis(relative);
  // Zero pose: the detector, then delta applied to it.
  update_zero_pose(sample, relative);
  // Axes and angles.
  update_output_axes(out);
  ElbowAngles angles;
  const bool angles_ok = decompose_angles(relative, out, angles);
  accumulate_sign_rotation(relative);
  // State and quality.
  update_state(sample.t_s, relative, out, angles);
  write_angles(angles_ok, angles, out);
  write_single_axis_angle(out);
  // auto's start phase: the magnetometers' agreement with the constraint, and the hand-over.
  hand_over_heading(sample.t_s, fit);
  return out;
}

template <int kWindow>
TrackerOutput BasicElbowTracker<kWindow>::skip_bad_sample(TrackerOutput out) {
  // Skipped whole: neither the filters nor the window see it.
  ++summary_.skipped_samples;
  out.heading_source = heading_.source_for_skipped_sample();
  out.hold = HoldReason::bad_sample;
  out.axes_valid = axis_estimator().has_estimate() && state_.have_axis_reference;
  if (out.axes_valid) {
    out.flexion_axis_upper = state_.flexion_sign * state_.flexion_reference;
    out.pronation_axis_fore = state_.pronation_sign * state_.pronation_reference;
  }
  return out;
}

template <int kWindow>
HoldReason BasicElbowTracker<kWindow>::step_axis_window(double t_s) {
  // While the constraint supplies the heading, the axes were converged on clean data and stay.
  if (heading_.window_paused()) {
    stepping_decimator_.restart();  // a group never spans the pause
    stepping_low_pass_.restart();   // nor does the low-pass
    return HoldReason::field_disturbed;
  }
  WindowSample group;
  if (!stepping_decimator_.add(heading_.window_sample(), group)) return last_window_hold_;
  WindowSample w;
  const bool ready = stepping_low_pass_.add(group, w);
  note_wobble(t_s);
  if (!ready) return last_window_hold_;
  stepping_window().push(w.gyr_upper_rad_s, w.gyr_fore_rad_s, w.q_upper, w.q_fore);
  stepping_window().set_heading_corroborated(heading_.heading_corroborated());
  stepping_window().set_rigid_mounts(stepping_low_pass_.rigid_mounts());
  const AxisStepReport step = stepping_window().step();
  last_window_hold_ = step.updated ? HoldReason::none : step.hold;
  return last_window_hold_;
}

template <int kWindow>
void BasicElbowTracker<kWindow>::note_wobble(double t_s) {
  summary_.window_high_frequency_share = stepping_low_pass_.high_frequency_share();
  if (summary_.window_low_pass_engaged || !stepping_low_pass_.engaged()) return;
  magnetometer_low_pass_.engage();  // auto's other window, in step
  summary_.window_low_pass_engaged = true;
  summary_.window_low_pass_engaged_t_s = t_s;
}

template <int kWindow>
AxisFit BasicElbowTracker<kWindow>::axis_fit() const {
  const AxisEstimator& estimator = axis_estimator();
  AxisFit fit;
  fit.has_estimate = estimator.has_estimate();
  fit.converged = estimator.converged();
  fit.flexion_axis_upper = estimator.flexion_axis();
  fit.pronation_axis_fore = estimator.pronation_axis();
  if (estimator.params().heading_mode == AxisHeadingMode::estimated) {
    fit.heading_offset_rad = estimator.heading_offset_rad();
    // Only auto's start phase compares it (the corroboration): no atan2 on the other ticks.
    if (heading_.in_start_phase()) fit.heading_window_rad = estimator.heading_window_rad();
    fit.heading_rating = estimator.heading_rating();
  }
  return fit;
}

template <int kWindow>
void BasicElbowTracker<kWindow>::update_zero_pose(const PairedSample& sample, const RelativeOrientation& relative) {
  if (std::isfinite(params_.zero_at_t_s) && !state_.zero_at_requested && sample.t_s >= params_.zero_at_t_s) {
    zero_pose_.request_capture();
    state_.zero_at_requested = true;
  }
  const ZeroPoseStatus zero_status =
      zero_pose_.update(sample.upper.gyr_rad_s, sample.upper.acc_m_s2, sample.fore.gyr_rad_s,
                        sample.fore.acc_m_s2, heading_.upper_from_fore_unturned());
  // A joint-still zero stays until a re-zero (the segments' first rest does not replace it).
  if (zero_status.event != ZeroPoseEvent::none && !state_.zero_from_joint) {
    take_zero_pose(zero_pose_.zero_pose(), zero_status.event, sample.t_s);
  }
  // Motion onset: the segments' first motion; after a joint-still zero (the arm moved already), the
  // joint's, while its detector still runs.
  const StillCheck joint_check = update_joint_zero_pose(sample, zero_status);
  const bool moving = (state_.zero_from_joint && joint_check != StillCheck::bad_sample)
                          ? joint_check == StillCheck::joint_rotating
                          : (zero_status.check == StillCheck::upper_rotating ||
                             zero_status.check == StillCheck::fore_rotating);
  if (state_.zero_pose_valid && !summary_.motion_started && moving) {
    summary_.motion_started = true;
    summary_.motion_onset_t_s = sample.t_s;
  }
  if (state_.zero_pose_valid && !state_.zero_heading_known) apply_heading_to_zero_pose(sample.t_s, relative);
}

template <int kWindow>
StillCheck BasicElbowTracker<kWindow>::update_joint_zero_pose(const PairedSample& sample,
                                                             const ZeroPoseStatus& segments) {
  // Only until the segments' first zero pose, and only where the segments are not resting together
  // (their zero, with its gyro bias, is preferred). Returns the joint detector's check (bad_sample
  // when it did not run).
  const bool active = params_.zero_pose_joint_still && !std::isfinite(params_.zero_at_t_s) &&
                      !zero_pose_.has_zero() && (!state_.zero_pose_valid || state_.zero_from_joint);
  if (!active) return StillCheck::bad_sample;
  // The segments' latest still run of 0.25 s or more (its accelerometers back it) gives the gyro bias
  // the joint detector allows R(1<-2)'s drift for; it stays once the segments move.
  Vec3 bias_upper = Vec3::Zero();
  Vec3 bias_fore = Vec3::Zero();
  if (zero_pose_.gyro_bias_candidate(bias_upper, bias_fore)) {
    joint_zero_pose_.set_gyro_bias_estimate(bias_upper, bias_fore);
    state_.segments_bias_valid = true;
    state_.segments_bias_upper_rad_s = bias_upper;
    state_.segments_bias_fore_rad_s = bias_fore;
  }
  const ZeroPoseStatus joint =
      joint_zero_pose_.update(sample.upper.gyr_rad_s, sample.upper.acc_m_s2, sample.fore.gyr_rad_s,
                              sample.fore.acc_m_s2, heading_.upper_from_fore_unturned());
  const bool take = joint.event == ZeroPoseEvent::captured ? segments.run_samples == 0
                                                           : joint.event == ZeroPoseEvent::refined && state_.zero_from_joint;
  if (take) {
    take_zero_pose(joint_zero_pose_.zero_pose(), joint.event, sample.t_s);
    state_.zero_from_joint = true;
    summary_.zero_pose_joint_still = true;
  }
  return joint.check;
}

template <int kWindow>
void BasicElbowTracker<kWindow>::take_zero_pose(const ZeroPose& zero, ZeroPoseEvent event, double t_s) {
  // A joint-still zero has no bias of its own (its segments move); the segments' short rest before
  // it, if any, has one, which the filters would otherwise run without.
  if (zero.gyro_bias_valid) {
    heading_.seed_gyro_bias(zero.gyro_bias_upper_rad_s, zero.gyro_bias_fore_rad_s);
  } else if (state_.segments_bias_valid && event == ZeroPoseEvent::captured) {
    heading_.seed_gyro_bias(state_.segments_bias_upper_rad_s, state_.segments_bias_fore_rad_s);
  }
  // The start's still pose: its inclination from the accelerometers (the filters' still carries the
  // bias integrated before the seed above). The joint-only pose moves, so its accelerometers do too;
  // a re-zero after motion meets filters whose bias has long been estimated, and its angles must
  // read zero at once in the pose it was taken in.
  const bool align = params_.zero_pose_gravity_aligned && zero.gyro_bias_valid && !summary_.motion_started;
  const Mat3 zero_r = align ? gravity_aligned(zero.r_upper_from_fore, zero.acc_dir_upper, zero.acc_dir_fore)
                            : zero.r_upper_from_fore;
  state_.zero_raw_upper_from_fore = zero_r;
  state_.zero_upper_from_fore = zero_r;
  state_.zero_acc_dir_fore = zero.acc_dir_fore;
  state_.zero_acc_dir_upper = zero.acc_dir_upper;
  state_.zero_heading_known = false;
  state_.zero_heading_cos_sum = 0.0;
  state_.zero_heading_sin_sum = 0.0;
  state_.zero_pose_valid = true;
  summary_.zero_pose_taken = true;
  if (event == ZeroPoseEvent::captured) summary_.zero_pose_t_s = t_s;
  if (state_.state == TrackerState::zeroing) state_.state = TrackerState::calibrating;
}

template <int kWindow>
void BasicElbowTracker<kWindow>::apply_heading_to_zero_pose(double t_s, const RelativeOrientation& relative) {
  // The zero pose was averaged with delta = 0; apply delta about the zero pose's vertical once
  // delta is known (at convergence; the filters' bias estimation keeps its drift small meanwhile).
  // Until then it follows the current delta, so the flexion-sign statistics see consistent angles;
  // from convergence to the lock it takes the rating-weighted circular mean of the window estimate
  // since convergence, so that one weakly observable stretch at the lock cannot set the zero.
  const bool heading_estimated = relative.heading_estimated;
  double zero_delta_rad = relative.delta_rad;
  if (heading_estimated && summary_.converged) {
    const AxisEstimator& estimator = axis_estimator();
    const double weight = std::isfinite(estimator.heading_rating()) ? clamp01(estimator.heading_rating()) : 0.0;
    const double window_rad = estimator.heading_window_rad();
    if (weight > 0.0 && std::isfinite(window_rad)) {
      double sin_w = 0.0, cos_w = 1.0;
      portable_sincos(window_rad, sin_w, cos_w);
      state_.zero_heading_cos_sum += weight * cos_w;
      state_.zero_heading_sin_sum += weight * sin_w;
    }
    if (state_.zero_heading_cos_sum != 0.0 || state_.zero_heading_sin_sum != 0.0) {
      zero_delta_rad = portable_atan2(state_.zero_heading_sin_sum, state_.zero_heading_cos_sum);
    }
  }
  state_.zero_upper_from_fore =
      heading_estimated && std::isfinite(zero_delta_rad)
          ? Mat3(rotation_about(state_.zero_acc_dir_upper, zero_delta_rad) * state_.zero_raw_upper_from_fore)
          : state_.zero_raw_upper_from_fore;
  state_.zero_heading_known =
      !heading_estimated || (summary_.converged && t_s - summary_.converged_t_s >= params_.heading_zero_lock_s);
}

template <int kWindow>
void BasicElbowTracker<kWindow>::update_output_axes(TrackerOutput& out) {
  const AxisEstimator& estimator = axis_estimator();
  if (!estimator.has_estimate()) return;
  update_signs(estimator.flexion_axis(), estimator.pronation_axis(), out.flexion_axis_upper, out.pronation_axis_fore);
  out.axes_valid = true;
}

template <int kWindow>
bool BasicElbowTracker<kWindow>::decompose_angles(const RelativeOrientation& relative, const TrackerOutput& out,
                                                  ElbowAngles& angles) {
  if (!out.axes_valid || !state_.zero_pose_valid ||
      !decomposer_.set_axes(state_.zero_upper_from_fore, out.flexion_axis_upper, out.pronation_axis_fore) ||
      !decomposer_.decompose(relative.upper_from_fore, angles)) {
    return false;
  }
  state_.carrying_abs_smoothed_rad +=
      carrying_alpha_ * (std::abs(angles.carrying_rad) - state_.carrying_abs_smoothed_rad);
  // Fixed heading: flexion-sign samples while the axes are trustworthy (with delta estimated the sign
  // comes from accumulate_sign_rotation's sums instead).
  if (state_.flexion_sign_locked || !summary_.motion_started || relative.heading_estimated) return true;
  const AxisEstimator& estimator = axis_estimator();
  const bool axes_trusted = std::max(estimator.flexion_axis_std_deg(), estimator.pronation_axis_std_deg()) <
                            params_.quality_axis_std_zero_deg;
  if (axes_trusted) {
    state_.flexion_sum_rad += angles.flexion_rad;
    ++state_.flexion_count;
  }
  return true;
}

template <int kWindow>
void BasicElbowTracker<kWindow>::accumulate_sign_rotation(const RelativeOrientation& relative) {
  if (state_.flexion_sign_locked || !summary_.motion_started || !state_.zero_pose_valid || !relative.heading_estimated) {
    return;
  }
  // R(delta) = q1^-1 Rz(delta) q2 = Rot(g, delta) U, with U = q1^-1 q2 and g the vertical in IMU1, and
  // Rot(g, delta) = cos(delta) (I - g g^T) + sin(delta) [g]x + g g^T: the sums of U, g g^T U and
  // [g]x U give sum R(delta) for any delta.
  const Mat3 unturned = heading_.upper_from_fore_unturned().toRotationMatrix();
  const Vec3 g = heading_.upper_orientation().conjugate() * Vec3::UnitZ();
  if (!unturned.allFinite() || !g.allFinite()) return;
  state_.sign_unturned_sum += unturned;
  state_.sign_vertical_sum += g * (g.transpose() * unturned);
  for (int c = 0; c < 3; ++c) state_.sign_cross_sum.col(c) += g.cross(Vec3(unturned.col(c)));
  ++state_.sign_rotation_count;
}

template <int kWindow>
bool BasicElbowTracker<kWindow>::flexion_sign_ready(const RelativeOrientation& relative) const {
  const double min_samples = params_.flexion_sign_min_s / sample_period_s(params_) - 1e-6;
  if (!relative.heading_estimated) return static_cast<double>(state_.flexion_count) >= min_samples;
  // delta must be rated now: it turns every summed sample.
  return static_cast<double>(state_.sign_rotation_count) >= min_samples &&
         axis_estimator().heading_rating() >= params_.flexion_sign_min_heading_rating;
}

template <int kWindow>
double BasicElbowTracker<kWindow>::mean_flexion_for_sign_rad(const RelativeOrientation& relative,
                                                             const TrackerOutput& out) const {
  if (!relative.heading_estimated) {
    return state_.flexion_count > 0 ? state_.flexion_sum_rad / static_cast<double>(state_.flexion_count) : 0.0;
  }
  if (state_.sign_rotation_count == 0 || !std::isfinite(relative.delta_rad)) return 0.0;
  double sin_d = 0.0, cos_d = 1.0;
  portable_sincos(relative.delta_rad, sin_d, cos_d);
  const Mat3 sum = cos_d * (state_.sign_unturned_sum - state_.sign_vertical_sum) + sin_d * state_.sign_cross_sum +
                   state_.sign_vertical_sum;
  // The rotation nearest the mean (its polar factor), decomposed like a sample. Fixed size: no heap.
  const Eigen::JacobiSVD<Mat3> svd(sum, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 u = svd.matrixU();
  if ((u * svd.matrixV().transpose()).determinant() < 0.0) u.col(2) = -u.col(2);
  const Mat3 mean_r = u * svd.matrixV().transpose();
  ElbowAngles mean_angles;
  if (!decompose_elbow(mean_r, state_.zero_upper_from_fore, out.flexion_axis_upper, out.pronation_axis_fore,
                       mean_angles)) {
    return 0.0;
  }
  return mean_angles.flexion_rad;
}

template <int kWindow>
void BasicElbowTracker<kWindow>::update_state(double t_s, const RelativeOrientation& relative, TrackerOutput& out,
                                              ElbowAngles& angles) {
  if (state_.state == TrackerState::calibrating && axis_estimator().converged() && state_.zero_pose_valid &&
      flexion_sign_ready(relative)) {
    // Lock the anatomical signs: flexion towards the larger (mean) excursion since the zero pose.
    const double mean_flexion_rad = mean_flexion_for_sign_rad(relative, out);
    if (std::abs(mean_flexion_rad) * kDegPerRad >= params_.flexion_sign_min_mean_deg) {
      summary_.flexion_sign_from_motion = true;
      if (mean_flexion_rad < 0.0) {
        state_.flexion_sign = -state_.flexion_sign;
        out.flexion_axis_upper = -out.flexion_axis_upper;
        angles.flexion_rad = -angles.flexion_rad;
        angles.carrying_rad = -angles.carrying_rad;  // c = a x b' flips with a
      }
    }
    state_.flexion_sign_locked = true;
    state_.pronation_sign_locked = true;
    state_.state = TrackerState::tracking;
    summary_.converged = true;
    summary_.converged_t_s = t_s;
  }
  out.state = state_.state;
  out.quality = out.axes_valid ? quality() : 0.0;
}

template <int kWindow>
void BasicElbowTracker<kWindow>::write_angles(bool angles_ok, const ElbowAngles& angles, TrackerOutput& out) {
  if (state_.state != TrackerState::tracking || !angles_ok) return;
  out.angles_valid = true;
  out.flexion_deg = angles.flexion_rad * kDegPerRad;
  out.pronation_deg = (params_.side == ArmSide::right ? 1.0 : -1.0) * angles.pronation_rad * kDegPerRad;
  out.carrying_deg = angles.carrying_rad * kDegPerRad;
}

template <int kWindow>
void BasicElbowTracker<kWindow>::hand_over_heading(double t_s, const AxisFit& fit) {
  const HandoverStep step = heading_.update_handover(t_s, state_.state == TrackerState::tracking, fit);
  WindowSample group;
  WindowSample w;
  if (!step.fill_magnetometer_window) {
    magnetometer_decimator_.restart();
    magnetometer_low_pass_.restart();
  } else if (magnetometer_decimator_.add(heading_.magnetometer_window_sample(), group) &&
             magnetometer_low_pass_.add(group, w)) {
    estimator_fixed_.push(w.gyr_upper_rad_s, w.gyr_fore_rad_s, w.q_upper, w.q_fore);
  }
  if (!step.handed_over) return;
  stepping_decimator_.restart();  // the fixed-delta window steps from here, on whole groups
  stepping_low_pass_.take_history_from(magnetometer_low_pass_);  // its low-pass goes on with the 9D history
  // The fixed-delta window (filled on the 9D filters) starts from the constraint's axes; the zero
  // pose, in the constraint's frame, is the true relative orientation and stays (locked).
  estimator_fixed_.start_from(estimator_heading_.flexion_axis(), estimator_heading_.pronation_axis());
  state_.zero_heading_known = true;
  summary_.magnetometer_handover = true;
  summary_.magnetometer_handover_t_s = t_s;
}

template <int kWindow>
void BasicElbowTracker<kWindow>::fit_single_axis(const RelativeOrientation& relative) {
  if (!params_.enable_single_axis || heading_.window_paused()) return;
  const WindowSample& w = heading_.window_sample();
  single_axis_.set_estimate_heading(relative.heading_estimated);
  single_axis_.push(w.gyr_upper_rad_s, w.gyr_fore_rad_s, w.q_upper, w.q_fore);
  // Only needed until the 2-DoF fit has converged; the search is the costly part.
  if (state_.state != TrackerState::tracking && state_.zero_pose_valid && summary_.motion_started) {
    single_axis_.fit();
  }
}

template <int kWindow>
void BasicElbowTracker<kWindow>::write_single_axis_angle(TrackerOutput& out) {
  if (!params_.enable_single_axis || state_.state == TrackerState::tracking || !state_.zero_pose_valid ||
      !single_axis_.has_fit()) {
    return;
  }
  const WindowSample& w = heading_.window_sample();
  const Mat3 now = single_axis_.upper_from_fore(w.q_upper, w.q_fore);
  SingleAxisOutputState& o = single_axis_out_;
  if (!o.decided && !decide_single_axis_kind(now)) return;
  if (!single_axis_.converged()) return;
  const double angle_rad = single_axis_.angle_rad(now, state_.zero_raw_upper_from_fore, state_.zero_acc_dir_upper,
                                                  o.is_pronation);
  const double angle_deg = o.sign * angle_rad * kDegPerRad;
  out.state = TrackerState::tracking;
  out.angles_valid = true;
  out.carrying_deg = 0.0;
  out.quality = clamp01(1.0 - single_axis_.residual_ratio() / params_.quality_residual_ratio_zero);
  if (o.is_pronation) {
    out.flexion_observed = false;
    out.pronation_deg = (params_.side == ArmSide::right ? 1.0 : -1.0) * angle_deg;
    out.hold = HoldReason::flexion_not_observed;
  } else {
    out.pronation_observed = false;
    out.flexion_deg = angle_deg;
    out.flexion_axis_upper = o.sign * single_axis_.axis_upper();
    out.axes_valid = true;
    out.hold = HoldReason::pronation_not_observed;
  }
}

template <int kWindow>
bool BasicElbowTracker<kWindow>::decide_single_axis_kind(const Mat3& now) {
  // Until decided, the flexion reading feeds the flexion sign (the larger mean excursion).
  SingleAxisOutputState& o = single_axis_out_;
  o.angle_sum_rad += single_axis_.angle_rad(now, state_.zero_raw_upper_from_fore, state_.zero_acc_dir_upper, false);
  ++o.angle_count;
  if (!single_axis_.converged()) return false;
  // Which DoF: the pronation axis is fixed in IMU2 and near the vertical there at the zero pose
  // (a forearm pointing down); the flexion axis is fixed in IMU1 and near horizontal in both
  // frames at the zero pose. Between the two bands the pose does not tell, and neither is given.
  const Vec3& u = single_axis_.axis_upper();
  const Vec3 u_fore = now.transpose() * u;
  const double fore_tilt_cos = std::abs(u_fore.dot(state_.zero_acc_dir_fore));
  const double upper_tilt_cos = std::abs(u.dot(state_.zero_acc_dir_upper));
  const bool pronation = fore_tilt_cos >= single_axis_pronation_cos_;
  const bool flexion = fore_tilt_cos <= single_axis_flexion_cos_ && upper_tilt_cos <= single_axis_flexion_cos_;
  if (!pronation && !flexion) return false;
  o.is_pronation = pronation;
  if (o.is_pronation) {
    o.sign = u_fore.dot(state_.zero_acc_dir_fore) >= 0.0 ? 1.0 : -1.0;
  } else {
    const double mean_rad = o.angle_sum_rad / static_cast<double>(o.angle_count);
    o.sign = std::abs(mean_rad) * kDegPerRad >= params_.flexion_sign_min_mean_deg && mean_rad < 0.0 ? -1.0 : 1.0;
  }
  o.decided = true;
  return true;
}

template class BasicElbowTracker<100>;
template class BasicElbowTracker<250>;
template class BasicElbowTracker<500>;
template class BasicElbowTracker<1000>;

}  // namespace elbowcal
