#include "elbowcal/relative_heading.hpp"

#include <algorithm>
#include <cmath>
#include <initializer_list>

#include "elbowcal/portable_math.hpp"

namespace elbowcal {

namespace {

double clamp01(double x) { return std::clamp(x, 0.0, 1.0); }

double sample_period_s(double sample_rate_hz) {
  return (std::isfinite(sample_rate_hz) && sample_rate_hz > 1.0) ? 1.0 / sample_rate_hz : 0.01;
}

HeadingMonitorParams monitor_params(const RelativeHeadingParams& p) {
  HeadingMonitorParams h = p.monitor;
  h.sample_rate_hz = 1.0 / sample_period_s(p.sample_rate_hz);
  return h;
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

// Rz(angle) as a unit quaternion.
Quat about_vertical(double angle_rad) {
  double sin_half = 0.0, cos_half = 1.0;
  portable_sincos(0.5 * angle_rad, sin_half, cos_half);
  return Quat(cos_half, 0.0, 0.0, sin_half);
}

// The window sample of one filter pair: rates less the bias estimates, orientations at the midpoint
// of the step from the previous ones (the first tick: the current ones).
WindowSample window_sample_of(const PairedSample& sample, const OrientationFilter<double>& upper,
                              const OrientationFilter<double>& fore, const Quat& q_upper, const Quat& q_fore,
                              bool have_previous, const Quat& previous_upper, const Quat& previous_fore) {
  WindowSample w;
  w.gyr_upper_rad_s = sample.upper.gyr_rad_s - upper.gyro_bias_rad_s();
  w.gyr_fore_rad_s = sample.fore.gyr_rad_s - fore.gyro_bias_rad_s();
  w.q_upper = have_previous ? midpoint(previous_upper, q_upper) : q_upper;
  w.q_fore = have_previous ? midpoint(previous_fore, q_fore) : q_fore;
  return w;
}

}  // namespace

RelativeHeading::RelativeHeading(const RelativeHeadingParams& params)
    : params_(params),
      sample_period_s_(sample_period_s(params.sample_rate_hz)),
      filter_upper_(params.filter, sample_period_s_),
      filter_fore_(params.filter, sample_period_s_),
      reference_upper_(params.filter, sample_period_s_),
      reference_fore_(params.filter, sample_period_s_),
      monitor_(monitor_params(params)) {
  state_.in_effect = params_.mode;
  state_.resolved = params_.mode != HeadingMode::automatic;
  state_.heading_estimated = params_.mode == HeadingMode::imu_6d;
}

void RelativeHeading::seed_gyro_bias(const Vec3& upper_rad_s, const Vec3& fore_rad_s) {
  for (OrientationFilter<double>* filter : {&filter_upper_, &reference_upper_}) {
    if (!filter->is_resting()) filter->seed_gyro_bias(upper_rad_s);
  }
  for (OrientationFilter<double>* filter : {&filter_fore_, &reference_fore_}) {
    if (!filter->is_resting()) filter->seed_gyro_bias(fore_rad_s);
  }
}

void RelativeHeading::update(const PairedSample& sample) {
  if (!state_.resolved) {
    // auto: a recording without magnetometers estimates delta (6d). One with them starts as 6d too
    // (on the reference filters) and hands R's heading to the 9D filters once they agree with it.
    const bool has_mag = sample.upper.has_mag && sample.fore.has_mag;
    state_.in_effect = has_mag ? HeadingMode::automatic : HeadingMode::imu_6d;
    state_.heading_estimated = true;
    state_.start_phase = has_mag;
    state_.resolved = true;
  }
  update_filters(sample);
  update_window_samples(sample);
  // auto after the hand-over: while the monitor gives the heading to the constraint, R and the
  // window's decision use last tick's source and delta (the monitor updates after the step). The
  // window pauses then: stepping the axes on samples corrected by a delta fitted with those same
  // axes lets both drift along the direction the joint leaves poorly observed.
  state_.constraint_heading = !state_.heading_estimated && state_.in_effect == HeadingMode::automatic &&
                              monitor_.source() == HeadingSource::constraint;
  state_.applied_delta_rad = state_.constraint_heading ? monitor_.applied_delta_rad() : 0.0;
  state_.window_paused = state_.constraint_heading;
}

void RelativeHeading::update_filters(const PairedSample& sample) {
  state_.use_mag = state_.in_effect != HeadingMode::imu_6d && sample.upper.has_mag && sample.fore.has_mag;
  if (state_.use_mag) {
    filter_upper_.update(sample.upper.gyr_rad_s, sample.upper.acc_m_s2, sample.upper.mag);
    filter_fore_.update(sample.fore.gyr_rad_s, sample.fore.acc_m_s2, sample.fore.mag);
  } else {
    filter_upper_.update(sample.upper.gyr_rad_s, sample.upper.acc_m_s2);
    filter_fore_.update(sample.fore.gyr_rad_s, sample.fore.acc_m_s2);
  }
  if (state_.in_effect == HeadingMode::automatic) {
    reference_upper_.update(sample.upper.gyr_rad_s, sample.upper.acc_m_s2);
    reference_fore_.update(sample.fore.gyr_rad_s, sample.fore.acc_m_s2);
  }
}

void RelativeHeading::update_window_samples(const PairedSample& sample) {
  // R, the zero pose and the window use the 9D filters (6d: the only filters), in auto's start phase
  // the 6D reference filters (exactly 6d). Each filter applies its gyro sample as the constant rate
  // of the step from the previous orientation to this one, so the window pairs the rates with the
  // step's midpoint: the step's end put R half a sample (|w| dt / 2) ahead of the rates, a residual
  // that delta and the flexion axis absorbed together (docs/axis-estimator.md).
  const Quat q_upper_mag = filter_upper_.orientation();
  const Quat q_fore_mag = filter_fore_.orientation();
  const bool have_previous = state_.have_previous;
  if (state_.start_phase) {
    state_.q_upper = reference_upper_.orientation();
    state_.q_fore = reference_fore_.orientation();
    window_ = window_sample_of(sample, reference_upper_, reference_fore_, state_.q_upper, state_.q_fore,
                               have_previous, state_.previous_reference_upper, state_.previous_reference_fore);
    magnetometer_window_ = window_sample_of(sample, filter_upper_, filter_fore_, q_upper_mag, q_fore_mag,
                                            have_previous, state_.previous_upper, state_.previous_fore);
  } else {
    state_.q_upper = q_upper_mag;
    state_.q_fore = q_fore_mag;
    window_ = window_sample_of(sample, filter_upper_, filter_fore_, q_upper_mag, q_fore_mag, have_previous,
                               state_.previous_upper, state_.previous_fore);
  }
  state_.q_upper_from_fore = (state_.q_upper.conjugate() * state_.q_fore).normalized();
  state_.previous_upper = q_upper_mag;
  state_.previous_fore = q_fore_mag;
  if (state_.in_effect == HeadingMode::automatic) {
    state_.previous_reference_upper = reference_upper_.orientation();
    state_.previous_reference_fore = reference_fore_.orientation();
    state_.mag_relative_heading_rad = heading_between(q_fore_mag, state_.previous_reference_fore) -
                                      heading_between(q_upper_mag, state_.previous_reference_upper);
  }
  state_.have_previous = true;
}

void RelativeHeading::update_monitor(const PairedSample& sample, const AxisFit& fit) {
  if (state_.in_effect == HeadingMode::automatic) monitor_.update_reference(state_.mag_relative_heading_rad);
  if (state_.heading_estimated) return;
  // The monitor sees the raw rates, the 9D orientations and the window's unsmoothed axes. After the
  // hand-over it trusts the (converged 6d) axes until the magnetometer window converges, counted
  // only on stepping ticks: a disturbance pauses the window, and dropping the trust then would
  // clear the monitor's delta mid-episode.
  if (fit.converged) state_.handover_trust_ticks = 0;
  const bool handover_trust = state_.handover_trust_ticks > 0;
  if (handover_trust && !state_.window_paused) --state_.handover_trust_ticks;
  monitor_.update(sample.upper.gyr_rad_s, sample.fore.gyr_rad_s, state_.q_upper, state_.q_fore,
                  fit.flexion_axis_upper, fit.pronation_axis_fore,
                  fit.has_estimate && (fit.converged || handover_trust));
}

RelativeOrientation RelativeHeading::relative_orientation(const PairedSample& sample, const AxisFit& fit) {
  update_monitor(sample, fit);
  RelativeOrientation r;
  r.heading_estimated = state_.heading_estimated;
  r.source = state_.heading_estimated ? HeadingSource::constraint : HeadingSource::magnetometer;
  r.upper_from_fore = state_.q_upper_from_fore.toRotationMatrix();
  if (state_.heading_estimated) {
    // R1^T Rz(delta) R2 with the stepping window's delta.
    r.delta_rad = fit.heading_offset_rad;
    if (std::isfinite(r.delta_rad)) {
      r.upper_from_fore =
          (state_.q_upper.conjugate() * about_vertical(r.delta_rad) * state_.q_fore).normalized().toRotationMatrix();
      r.heading_valid = true;
      r.heading_offset_deg = r.delta_rad * kDegPerRad;
      r.heading_rating = std::isfinite(fit.heading_rating) ? clamp01(fit.heading_rating) : 0.0;
    }
    return r;
  }
  if (state_.constraint_heading) {
    // The forearm's frame turned by the monitor's delta about the vertical.
    const Quat q_fore_applied = (about_vertical(state_.applied_delta_rad) * state_.q_fore).normalized();
    r.upper_from_fore = (state_.q_upper.conjugate() * q_fore_applied).normalized().toRotationMatrix();
    r.source = HeadingSource::constraint;
  }
  r.heading_valid = fit.has_estimate;
  r.heading_offset_deg = monitor_.disagreement_rad() * kDegPerRad;
  r.heading_rating = clamp01(monitor_.rating());
  return r;
}

HandoverStep RelativeHeading::update_handover(double t_s, bool tracking, const AxisFit& fit) {
  HandoverStep step;
  if (!state_.start_phase) return step;
  // With 9D frames R1m = Rz(h_u) R1, R2m = Rz(h_f) R2 (R1, R2 the 6D reference frames),
  // R1m^T R2m = R1^T Rz(h_f - h_u) R2: the magnetometers agree with the constraint when h = delta.
  const double disagreement_rad = wrap_pi(state_.mag_relative_heading_rad - fit.heading_offset_rad);
  state_.handover_disagreement_rad = std::isfinite(disagreement_rad) ? disagreement_rad : kPi;
  const bool rated = state_.use_mag && fit.has_estimate && std::isfinite(fit.heading_rating) &&
                     fit.heading_rating >= params_.handover_min_rating;
  const bool agrees = std::abs(state_.handover_disagreement_rad) * kDegPerRad < params_.handover_agree_deg;
  // The corroboration compares the window's own delta: the published one lags it by its 1 s low pass.
  const double window_disagreement_rad = wrap_pi(state_.mag_relative_heading_rad - fit.heading_window_rad);
  update_corroboration(fit, rated, std::abs(window_disagreement_rad) * kDegPerRad < params_.handover_agree_deg);
  const bool comparable = state_.use_mag && tracking && fit.converged;
  const bool judged = comparable && rated;
  const bool disagrees = judged && !agrees;
  if (!comparable || disagrees) {
    // Nothing to compare with yet, or a disagreement (a disturbed field, a 9D filter still
    // converging): start over, and anchor the monitor's gyro reference only on a confirmed field.
    state_.handover_agree_ticks = 0;
    monitor_.restart_reference();
    return step;
  }
  if (judged) ++state_.handover_agree_ticks;  // unjudged (delta held: rest, weak excitation): the count holds
  if (state_.handover_agree_ticks == 0) return step;
  // While they agree the magnetometer window fills (no step), so that at the hand-over it holds the
  // samples of the confirmed field (handover_agree_s = M / rate: all of them at M = 500).
  step.fill_magnetometer_window = true;
  if (!judged) return step;
  if (static_cast<double>(state_.handover_agree_ticks) * sample_period_s_ < params_.handover_agree_s) return step;

  // Hand over. The monitor watches from the first 9D tick: the axes are the converged 6d ones until
  // the magnetometer window converges (for at most handover_trust_ticks of its steps), and the
  // disagreement is 0 by the agreement just seen; waiting for both (about 2.5 s) let a disturbance
  // that began at the hand-over into the window and the reference.
  step.handed_over = true;
  state_.handover_trust_ticks = params_.handover_trust_ticks;
  monitor_.arm_baseline();
  state_.start_phase = false;
  state_.heading_corroborated = false;
  state_.heading_estimated = false;
  state_.handed_over = true;
  state_.handover_t_s = t_s;
  return step;
}

void RelativeHeading::update_corroboration(const AxisFit& fit, bool rated, bool agrees) {
  // Before convergence too: two independent headings that agree for a while bound delta's error by
  // the agreement tolerance, where the constraint alone needs 4 s of motion to trust its delta. A
  // rated disagreement, or no estimate, breaks the run; an unrated tick (delta held) keeps it.
  if (!fit.has_estimate || (rated && !agrees) || !state_.use_mag) {
    state_.corroborate_ticks = 0;
  } else if (rated) {
    ++state_.corroborate_ticks;
  }
  state_.heading_corroborated =
      static_cast<double>(state_.corroborate_ticks) * sample_period_s_ >= params_.corroborate_agree_s - 1e-9;
}

}  // namespace elbowcal
