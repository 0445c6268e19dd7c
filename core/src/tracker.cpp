#include "elbowcal/tracker.hpp"

#include <algorithm>
#include <cmath>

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

double sample_period_s(const TrackerParams& p) {
  return (std::isfinite(p.sample_rate_hz) && p.sample_rate_hz > 1.0) ? 1.0 / p.sample_rate_hz : 0.01;
}

ZeroPoseParams zero_pose_params(const TrackerParams& p) {
  ZeroPoseParams z;
  z.sample_rate_hz = 1.0 / sample_period_s(p);
  z.automatic_capture = !std::isfinite(p.zero_at_t_s);
  return z;
}

HeadingMonitorParams heading_monitor_params(const TrackerParams& p) {
  HeadingMonitorParams h = p.heading_monitor;
  h.sample_rate_hz = 1.0 / sample_period_s(p);
  return h;
}

// The still pose's mean gyro is the filter's bias, unless the filter is resting and estimating it
// itself (its rest detector needs rest_min_s; the zero pose a shorter rest): without it, the
// vertical component of a bias stays unobserved in 6D and the relative heading drifts.
void seed_bias_unless_resting(OrientationFilter<double>& filter, const Vec3& still_mean_gyr_rad_s) {
  if (!filter.is_resting()) filter.seed_gyro_bias(still_mean_gyr_rad_s);
}

// Heading of the earth-frame rotation from the 6D filter's frame to the 9D one [rad].
double heading_between(const Quat& q_9d, const Quat& q_6d) {
  const Quat d = q_9d * q_6d.conjugate();
  return 2.0 * portable_atan2(d.z(), d.w());
}

// The geodesic midpoint of two unit quaternions: their normalised sum (sign-matched), exact, no trig.
Quat midpoint(const Quat& from, const Quat& to) {
  const double sign = from.dot(to) < 0.0 ? -1.0 : 1.0;
  const Quat sum(sign * from.w() + to.w(), sign * from.x() + to.x(), sign * from.y() + to.y(),
                 sign * from.z() + to.z());
  const double n = sum.norm();
  return n > 1e-9 ? Quat(sum.coeffs() / n) : to;
}

// q with its earth frame turned by delta about the vertical: Rz(delta) R.
Quat turned_about_vertical(const Quat& q, double delta_rad) {
  double sin_half = 0.0, cos_half = 1.0;
  portable_sincos(0.5 * delta_rad, sin_half, cos_half);
  return (Quat(cos_half, 0.0, 0.0, sin_half) * q).normalized();
}

JointAxisEstimatorParams axis_params(const TrackerParams& p, AxisHeadingMode mode) {
  JointAxisEstimatorParams a;
  a.heading_mode = mode;
  a.sample_rate_hz = 1.0 / sample_period_s(p);
  // The estimator's defaults are in samples for 100 Hz; scale the time-like ones to the rate.
  const double scale = (1.0 / sample_period_s(p)) / 100.0;
  a.min_samples = std::max(10, static_cast<int>(std::lround(a.min_samples * scale)));
  a.rest_hold_samples = std::max(3, static_cast<int>(std::lround(a.rest_hold_samples * scale)));
  a.min_moving_samples = std::max(5, static_cast<int>(std::lround(a.min_moving_samples * scale)));
  a.heading_converge_min_moving_samples =
      std::max(10, static_cast<int>(std::lround(a.heading_converge_min_moving_samples * scale)));
  return a;
}

}  // namespace

template <int kWindow>
BasicElbowTracker<kWindow>::BasicElbowTracker(const TrackerParams& params)
    : params_(params),
      filter_upper_(params.filter, sample_period_s(params)),
      filter_fore_(params.filter, sample_period_s(params)),
      zero_pose_(zero_pose_params(params)),
      estimator_fixed_(axis_params(params, AxisHeadingMode::fixed)),
      estimator_heading_(axis_params(params, AxisHeadingMode::estimated)),
      heading_monitor_(heading_monitor_params(params)),
      reference_upper_(params.filter, sample_period_s(params)),
      reference_fore_(params.filter, sample_period_s(params)) {
  heading_in_effect_ = params_.heading;
  heading_resolved_ = params_.heading != HeadingMode::automatic;
  heading_estimated_ = params_.heading == HeadingMode::imu_6d;
  const double tau = params_.carrying_smoothing_s > 0.0 ? params_.carrying_smoothing_s : 2.0;
  carrying_alpha_ = std::clamp(sample_period_s(params_) / tau, 0.0, 1.0);
  axis_alpha_ = params_.axis_smoothing_s > 0.0
                    ? std::clamp(sample_period_s(params_) / params_.axis_smoothing_s, 0.0, 1.0)
                    : 1.0;
}

template <int kWindow>
void BasicElbowTracker<kWindow>::request_rezero() { zero_pose_.request_rezero(); }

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
  if (state_.state == TrackerState::tracking && axes_held_ && state_.smoothing_started) {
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
  out.heading_source = heading_estimated_ ? HeadingSource::constraint : HeadingSource::magnetometer;

  if (!std::isfinite(sample.t_s) || !is_finite(sample.upper) || !is_finite(sample.fore)) {
    // Skipped whole: neither the filters nor the window see it.
    ++summary_.skipped_samples;
    out.hold = HoldReason::bad_sample;
    out.axes_valid = estimator().has_estimate() && state_.have_axis_reference;
    if (out.axes_valid) {
      out.flexion_axis_upper = state_.flexion_sign * state_.flexion_reference;
      out.pronation_axis_fore = state_.pronation_sign * state_.pronation_reference;
    }
    return out;
  }

  if (!heading_resolved_) {
    // auto: a recording without magnetometers estimates delta (6d). One with them starts as 6d too
    // (on the reference filters) and hands R's heading to the 9d filters once they agree with it.
    const bool has_mag = sample.upper.has_mag && sample.fore.has_mag;
    heading_in_effect_ = has_mag ? HeadingMode::automatic : HeadingMode::imu_6d;
    heading_estimated_ = true;
    start_phase_ = has_mag;
    heading_resolved_ = true;
  }
  const bool use_mag =
      heading_in_effect_ != HeadingMode::imu_6d && sample.upper.has_mag && sample.fore.has_mag;
  if (use_mag) {
    filter_upper_.update(sample.upper.gyr_rad_s, sample.upper.acc_m_s2, sample.upper.mag);
    filter_fore_.update(sample.fore.gyr_rad_s, sample.fore.acc_m_s2, sample.fore.mag);
  } else {
    filter_upper_.update(sample.upper.gyr_rad_s, sample.upper.acc_m_s2);
    filter_fore_.update(sample.fore.gyr_rad_s, sample.fore.acc_m_s2);
  }
  const bool automatic = heading_in_effect_ == HeadingMode::automatic;
  if (automatic) {
    reference_upper_.update(sample.upper.gyr_rad_s, sample.upper.acc_m_s2);
    reference_fore_.update(sample.fore.gyr_rad_s, sample.fore.acc_m_s2);
  }
  // The 9d filters' orientations (6d mode: the only filters), and the ones the window, the zero
  // pose and the angles use: in auto's start phase the 6D reference filters (exactly 6d).
  const Quat q_upper_mag = filter_upper_.orientation();
  const Quat q_fore_mag = filter_fore_.orientation();
  const OrientationFilter<double>& used_upper = start_phase_ ? reference_upper_ : filter_upper_;
  const OrientationFilter<double>& used_fore = start_phase_ ? reference_fore_ : filter_fore_;
  const Quat q_upper = used_upper.orientation();
  const Quat q_fore = used_fore.orientation();
  const Quat q_upper_from_fore = (q_upper.conjugate() * q_fore).normalized();  // delta = 0
  // The orientations that belong with this tick's gyro samples: each filter applies its sample as
  // the constant rate of the step from the previous orientation to this one, so the sample's instant
  // is the step's midpoint. Pairing it with the step's end put the relative orientation half a
  // sample (|w| dt / 2, ~1 deg at the forearm's peak rate) ahead of the rates: a residual that the
  // heading offset and the flexion axis absorbed together (docs/axis-estimator.md).
  const bool have_previous = state_.have_previous_orientation;
  const Quat q_upper_mag_window = have_previous ? midpoint(state_.previous_upper, q_upper_mag) : q_upper_mag;
  const Quat q_fore_mag_window = have_previous ? midpoint(state_.previous_fore, q_fore_mag) : q_fore_mag;
  Quat q_upper_window = q_upper_mag_window;
  Quat q_fore_window = q_fore_mag_window;
  if (start_phase_) {
    q_upper_window = have_previous ? midpoint(state_.previous_reference_upper, q_upper) : q_upper;
    q_fore_window = have_previous ? midpoint(state_.previous_reference_fore, q_fore) : q_fore;
  }
  state_.previous_upper = q_upper_mag;
  state_.previous_fore = q_fore_mag;
  if (automatic) {
    state_.previous_reference_upper = reference_upper_.orientation();
    state_.previous_reference_fore = reference_fore_.orientation();
  }
  state_.have_previous_orientation = true;

  // Zero pose.
  if (std::isfinite(params_.zero_at_t_s) && !state_.zero_at_requested && sample.t_s >= params_.zero_at_t_s) {
    zero_pose_.request_capture();
    state_.zero_at_requested = true;
  }
  const ZeroPoseStatus zero_status =
      zero_pose_.update(sample.upper.gyr_rad_s, sample.upper.acc_m_s2, sample.fore.gyr_rad_s,
                        sample.fore.acc_m_s2, q_upper_from_fore);
  if (zero_status.event != ZeroPoseEvent::none) {
    const ZeroPose& zero = zero_pose_.zero_pose();
    seed_bias_unless_resting(filter_upper_, zero.gyro_bias_upper_rad_s);
    seed_bias_unless_resting(filter_fore_, zero.gyro_bias_fore_rad_s);
    if (automatic) {
      seed_bias_unless_resting(reference_upper_, zero.gyro_bias_upper_rad_s);
      seed_bias_unless_resting(reference_fore_, zero.gyro_bias_fore_rad_s);
    }
    state_.zero_raw_upper_from_fore = zero.r_upper_from_fore;
    state_.zero_upper_from_fore = zero.r_upper_from_fore;
    state_.zero_acc_dir_fore = zero.acc_dir_fore;
    state_.zero_acc_dir_upper = zero.acc_dir_upper;
    state_.zero_heading_known = false;
    state_.zero_heading_cos_sum = 0.0;
    state_.zero_heading_sin_sum = 0.0;
    state_.zero_pose_valid = true;
    summary_.zero_pose_taken = true;
    if (zero_status.event == ZeroPoseEvent::captured) summary_.zero_pose_t_s = sample.t_s;
    if (state_.state == TrackerState::zeroing) state_.state = TrackerState::calibrating;
  }
  if (state_.zero_pose_valid && !summary_.motion_started &&
      (zero_status.check == StillCheck::upper_rotating || zero_status.check == StillCheck::fore_rotating)) {
    summary_.motion_started = true;
    summary_.motion_onset_t_s = sample.t_s;
  }

  // auto with magnetometers: while the monitor hands the heading to the constraint, the window and
  // the angles see the forearm's frame turned by the constraint's delta (R1^T Rz(delta) R2).
  const bool monitored = !heading_estimated_;
  const bool constraint_heading = monitored && automatic && heading_monitor_.source() == HeadingSource::constraint;
  const Quat q_fore_applied =
      constraint_heading ? turned_about_vertical(q_fore, heading_monitor_.applied_delta_rad()) : q_fore;

  // One optimisation step on the window. While the constraint supplies the heading, the axes were
  // converged on clean data and stay: the window pauses, because stepping the axes on samples
  // corrected by the monitor's delta (itself fitted with these axes) lets both drift together
  // along the direction the joint leaves poorly observed.
  axes_held_ = constraint_heading;
  if (axes_held_) {
    out.hold = HoldReason::field_disturbed;
  } else {
    // The rates the filters integrated: the gyro less each filter's bias estimate, so that the
    // window's rates and orientations agree. A raw bias of 0.5 deg/s per axis (0.015 rad/s) is as
    // large a residual as a degree of axis error causes at half speed (~1 rad/s).
    // (constraint_heading is false here: q_fore_applied is q_fore.)
    estimator().push(sample.upper.gyr_rad_s - used_upper.gyro_bias_rad_s(),
                     sample.fore.gyr_rad_s - used_fore.gyro_bias_rad_s(), q_upper_window, q_fore_window);
    const AxisStepReport step = estimator().step();
    out.hold = step.updated ? HoldReason::none : step.hold;
  }
  double mag_relative_heading_rad = 0.0;  // h: the 9d frames' relative heading against the 6D ones
  if (automatic) {
    mag_relative_heading_rad = heading_between(q_fore_mag, reference_fore_.orientation()) -
                               heading_between(q_upper_mag, reference_upper_.orientation());
    heading_monitor_.update_reference(mag_relative_heading_rad);
  }
  if (monitored) {
    // The monitor sees the raw 9d orientations and the estimator's (unsmoothed) axes.
    if (estimator().converged()) state_.handover_trust_ticks = 0;
    const bool handover_trust = state_.handover_trust_ticks > 0;
    // Counted only on stepping ticks: while a disturbance pauses the window the 9d estimator cannot
    // converge, and dropping the trust then would clear the monitor's delta mid-episode.
    if (handover_trust && !axes_held_) --state_.handover_trust_ticks;
    heading_monitor_.update(sample.upper.gyr_rad_s, sample.fore.gyr_rad_s, q_upper, q_fore,
                            estimator().flexion_axis(), estimator().pronation_axis(),
                            estimator().has_estimate() && (estimator().converged() || handover_trust));
  }

  // Relative orientation with the heading offset: R1^T Rz(delta) R2 = Rot(R1^T z, delta) R1^T R2.
  const bool heading_estimated = heading_estimated_;
  const double delta_rad = heading_estimated ? estimator().heading_offset_rad() : 0.0;
  Mat3 r_upper_from_fore = q_upper_from_fore.toRotationMatrix();
  if (heading_estimated && std::isfinite(delta_rad)) {
    double sin_half = 0.0, cos_half = 1.0;
    portable_sincos(0.5 * delta_rad, sin_half, cos_half);
    const Quat rz(cos_half, 0.0, 0.0, sin_half);
    r_upper_from_fore = (q_upper.conjugate() * rz * q_fore).normalized().toRotationMatrix();
    out.heading_valid = true;
    out.heading_offset_deg = delta_rad * kDegPerRad;
    out.heading_rating = std::isfinite(estimator().heading_rating()) ? clamp01(estimator().heading_rating()) : 0.0;
    out.heading_source = HeadingSource::constraint;
  } else if (monitored) {
    if (constraint_heading) {
      r_upper_from_fore = (q_upper.conjugate() * q_fore_applied).normalized().toRotationMatrix();
    }
    out.heading_valid = estimator().has_estimate();
    out.heading_offset_deg = heading_monitor_.disagreement_rad() * kDegPerRad;
    out.heading_rating = clamp01(heading_monitor_.rating());
    out.heading_source = constraint_heading ? HeadingSource::constraint : HeadingSource::magnetometer;
    summary_.heading_source_switches = heading_monitor_.state().switches;
  }
  if (out.heading_source == HeadingSource::constraint) ++summary_.constraint_heading_ticks;
  // The zero pose was averaged with delta = 0; apply delta about the zero pose's vertical once
  // delta is known (at convergence; the filters' bias estimation keeps its drift small meanwhile).
  // Until then it follows the current delta, so the flexion-sign statistics see consistent angles;
  // from convergence to the lock it takes the rating-weighted circular mean of the window estimate
  // since convergence, so that one weakly observable stretch at the lock cannot set the zero.
  if (state_.zero_pose_valid && !state_.zero_heading_known) {
    double zero_delta_rad = delta_rad;
    if (heading_estimated && summary_.converged) {
      const double weight = std::isfinite(estimator().heading_rating()) ? clamp01(estimator().heading_rating()) : 0.0;
      const double window_rad = estimator().heading_window_rad();
      if (weight > 0.0 && std::isfinite(window_rad)) {
        double sin_w = 0.0, cos_w = 1.0;
        portable_sincos(window_rad, sin_w, cos_w);
        state_.zero_heading_cos_sum += weight * cos_w;
        state_.zero_heading_sin_sum += weight * sin_w;
      }
      if (state_.zero_heading_cos_sum != 0.0 || state_.zero_heading_sin_sum != 0.0) {
        zero_delta_rad = std::atan2(state_.zero_heading_sin_sum, state_.zero_heading_cos_sum);
      }
    }
    state_.zero_upper_from_fore =
        heading_estimated && std::isfinite(zero_delta_rad)
            ? Mat3(rotation_about(state_.zero_acc_dir_upper, zero_delta_rad) * state_.zero_raw_upper_from_fore)
            : state_.zero_raw_upper_from_fore;
    state_.zero_heading_known =
        !heading_estimated ||
        (summary_.converged && sample.t_s - summary_.converged_t_s >= params_.heading_zero_lock_s);
  }

  if (estimator().has_estimate()) {
    update_signs(estimator().flexion_axis(), estimator().pronation_axis(), out.flexion_axis_upper,
                 out.pronation_axis_fore);
    out.axes_valid = true;
  }

  ElbowAngles angles;
  bool angles_ok = false;
  if (out.axes_valid && state_.zero_pose_valid &&
      decomposer_.set_axes(state_.zero_upper_from_fore, out.flexion_axis_upper, out.pronation_axis_fore)) {
    angles_ok = decomposer_.decompose(r_upper_from_fore, angles);
  }
  if (angles_ok) {
    state_.carrying_abs_smoothed_rad +=
        carrying_alpha_ * (std::abs(angles.carrying_rad) - state_.carrying_abs_smoothed_rad);
    const bool heading_trusted =
        !heading_estimated || estimator().heading_rating() >= params_.flexion_sign_min_heading_rating;
    const bool axes_trusted = std::max(estimator().flexion_axis_std_deg(), estimator().pronation_axis_std_deg()) <
                              params_.quality_axis_std_zero_deg;
    if (!state_.flexion_sign_locked && summary_.motion_started && heading_trusted && axes_trusted) {
      state_.flexion_sum_rad += angles.flexion_rad;
      ++state_.flexion_count;
    }
  }

  if (state_.state == TrackerState::calibrating && estimator().converged() && state_.zero_pose_valid &&
      state_.flexion_count >= params_.flexion_sign_min_samples) {
    // Lock the anatomical signs: flexion towards the larger (mean) excursion since the zero pose.
    const double mean_flexion_rad =
        state_.flexion_count > 0 ? state_.flexion_sum_rad / static_cast<double>(state_.flexion_count) : 0.0;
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
    summary_.converged_t_s = sample.t_s;
  }

  out.state = state_.state;
  out.quality = out.axes_valid ? quality() : 0.0;
  if (state_.state == TrackerState::tracking && angles_ok) {
    out.angles_valid = true;
    out.flexion_deg = angles.flexion_rad * kDegPerRad;
    out.pronation_deg = (params_.side == ArmSide::right ? 1.0 : -1.0) * angles.pronation_rad * kDegPerRad;
    out.carrying_deg = angles.carrying_rad * kDegPerRad;
  }
  if (start_phase_) update_handover(sample, use_mag, mag_relative_heading_rad, q_upper_mag_window, q_fore_mag_window);
  return out;
}

template <int kWindow>
void BasicElbowTracker<kWindow>::update_handover(const PairedSample& sample, bool use_mag,
                                                 double mag_relative_heading_rad, const Quat& q_upper_mag_window,
                                                 const Quat& q_fore_mag_window) {
  // With 9d frames R1m = Rz(h_u) R1, R2m = Rz(h_f) R2 (R1, R2 the 6D reference frames),
  // R1m^T R2m = R1^T Rz(h_f - h_u) R2: the magnetometers agree with the constraint when h = delta.
  const AxisEstimator& constraint = estimator_heading_;
  const double disagreement_rad = wrap_pi(mag_relative_heading_rad - constraint.heading_offset_rad());
  state_.handover_disagreement_rad = std::isfinite(disagreement_rad) ? disagreement_rad : kPi;
  const bool comparable = use_mag && state_.state == TrackerState::tracking && constraint.converged();
  const bool judged = comparable && std::isfinite(constraint.heading_rating()) &&
                      constraint.heading_rating() >= params_.handover_min_rating;
  if (!comparable) {
    // Nothing to compare with yet: the count and the gyro reference start when delta is trusted.
    state_.handover_agree_ticks = 0;
    heading_monitor_.restart_reference();
    return;
  }
  if (judged && std::abs(state_.handover_disagreement_rad) * kDegPerRad >= params_.handover_agree_deg) {
    // Disagreement (a disturbed field, a 9d filter still converging): start over, and anchor the
    // monitor's gyro reference only on a field the constraint has confirmed.
    state_.handover_agree_ticks = 0;
    heading_monitor_.restart_reference();
    return;
  }
  if (judged) ++state_.handover_agree_ticks;  // unjudged (delta held: rest, weak excitation): the count holds
  if (state_.handover_agree_ticks == 0) return;
  // While they agree, the 9d filters' window fills (no step), so that at the hand-over it holds the
  // samples of the confirmed field (handover_agree_s = M / rate: all of them at M = 500).
  estimator_fixed_.push(sample.upper.gyr_rad_s - filter_upper_.gyro_bias_rad_s(),
                        sample.fore.gyr_rad_s - filter_fore_.gyro_bias_rad_s(), q_upper_mag_window,
                        q_fore_mag_window);
  if (!judged) return;
  if (static_cast<double>(state_.handover_agree_ticks) * sample_period_s(params_) < params_.handover_agree_s) return;

  // Hand over: the fixed-delta window (filled on the 9d filters) starts from the constraint's axes;
  // the zero pose, in the constraint's frame, is the true relative orientation and stays (locked).
  estimator_fixed_.start_from(constraint.flexion_axis(), constraint.pronation_axis());
  // The monitor watches from the first 9d tick: the axes are the converged 6d ones until the 9d
  // window re-converges (for at most one window length of steps, should it not), and the
  // disagreement is 0 by the agreement just seen. (Waiting for both,
  // about 2.5 s, let a disturbance that began at the hand-over into the window and the reference.)
  state_.handover_trust_ticks = static_cast<uint32_t>(kWindow);
  heading_monitor_.arm_baseline();
  state_.zero_heading_known = true;
  start_phase_ = false;
  heading_estimated_ = false;
  summary_.magnetometer_handover = true;
  summary_.magnetometer_handover_t_s = sample.t_s;
}

template class BasicElbowTracker<100>;
template class BasicElbowTracker<250>;
template class BasicElbowTracker<500>;
template class BasicElbowTracker<1000>;

}  // namespace elbowcal
