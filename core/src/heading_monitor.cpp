#include "elbowcal/heading_monitor.hpp"

#include <algorithm>
#include <cmath>

#include "elbowcal/portable_math.hpp"

namespace elbowcal {

const char* to_string(HeadingSource s) {
  switch (s) {
    case HeadingSource::magnetometer: return "magnetometer";
    case HeadingSource::constraint: return "constraint";
  }
  return "?";
}

HeadingMonitor::HeadingMonitor(const HeadingMonitorParams& params) : params_(params) {
  const double rate_hz =
      std::isfinite(params_.sample_rate_hz) && params_.sample_rate_hz > 1.0 ? params_.sample_rate_hz : 100.0;
  const double tau_samples = std::max(1.0, params_.time_constant_s * rate_hz);
  forget_ = 1.0 - 1.0 / tau_samples;
  horizon_samples_ = tau_samples;
  baseline_alpha_ = std::clamp(1.0 / std::max(1.0, params_.baseline_time_constant_s * rate_hz), 0.0, 1.0);
  // Critically damped alpha-beta tracker with discount factor lambda per tick.
  const double lambda = 1.0 - 1.0 / std::max(1.0, params_.reference_time_constant_s * rate_hz);
  reference_alpha_ = 1.0 - lambda * lambda;
  reference_beta_ = (1.0 - lambda) * (1.0 - lambda);
  warmup_ticks_ = static_cast<uint64_t>(std::max(1.0, std::round(params_.reference_warmup_s * rate_hz)));
  max_constraint_ticks_ = static_cast<uint32_t>(std::max(1.0, std::round(params_.max_constraint_s * rate_hz)));
  hold_ticks_ = static_cast<uint32_t>(std::max(1.0, std::round(params_.switch_back_hold_s * rate_hz)));
  reset();
}

void HeadingMonitor::reset() { state_ = HeadingMonitorState{}; }


void HeadingMonitor::update_reference(double h_rad) {
  if (!std::isfinite(h_rad) || std::abs(h_rad) > 100.0) return;
  if (!state_.reference_started || state_.reanchor) {
    if (!state_.reference_started) state_.reference_rate_rad_per_tick = 0.0;  // a re-anchor keeps the drift rate
    state_.reanchor = false;
    state_.reference_level_rad = h_rad - state_.reference_rate_rad_per_tick;
    state_.reference_started = true;
  }
  const double predicted = state_.reference_level_rad + state_.reference_rate_rad_per_tick;
  const double innovation = wrap_pi(h_rad - predicted);
  state_.reference_innovation_rad = innovation;
  if (state_.source == HeadingSource::magnetometer) {
    state_.reference_level_rad = wrap_pi(predicted + reference_alpha_ * innovation);
    state_.reference_rate_rad_per_tick += reference_beta_ * innovation;
    ++state_.reference_ticks;
  } else {
    state_.reference_level_rad = wrap_pi(predicted);  // coast through the disturbance
  }
}

void HeadingMonitor::restart_reference() {
  state_.reference_started = false;
  state_.reanchor = false;
  state_.reference_level_rad = 0.0;
  state_.reference_rate_rad_per_tick = 0.0;
  state_.reference_innovation_rad = 0.0;
  state_.reference_ticks = 0;
}

void HeadingMonitor::arm_baseline() {
  state_.baseline_rad = 0.0;
  state_.baseline_samples = std::max<uint64_t>(state_.baseline_samples, hold_ticks_);
}

void HeadingMonitor::update(const Vec3& gyr_upper_rad_s, const Vec3& gyr_fore_rad_s, const Quat& q_upper,
                            const Quat& q_fore, const Vec3& flexion_axis_upper, const Vec3& pronation_axis_fore,
                            bool axes_trusted) {
  if (!gyr_upper_rad_s.allFinite() || !gyr_fore_rad_s.allFinite() || !q_upper.coeffs().allFinite() ||
      !q_fore.coeffs().allFinite() || !flexion_axis_upper.allFinite() || !pronation_axis_fore.allFinite()) {
    return;
  }
  const double nu = q_upper.squaredNorm();
  const double nf = q_fore.squaredNorm();
  const double na = flexion_axis_upper.squaredNorm();
  const double nb = pronation_axis_fore.squaredNorm();
  if (!(nu > 0.25 && nf > 0.25 && na > 0.25 && nb > 0.25)) return;
  if (!axes_trusted) {
    // Before convergence the axes are guesses: a delta fitted with them means nothing. Start afresh
    // (delta = 0, no information) once they are trusted; the source stays where it is.
    state_.delta_rad = 0.0;
    state_.baseline_rad = 0.0;
    state_.weight_sum = 0.0;
    state_.weighted_delta_sum = 0.0;
    state_.information_rad2_s2 = 0.0;
    state_.observable = false;
    state_.rating = 0.0;
    state_.baseline_samples = 0;
    return;
  }

  // Earth coordinates of IMU1's filter frame: A = R1 a, W1 = R1 w1; forearm side turned by delta.
  const Mat3 r1 = q_upper.normalized().toRotationMatrix();
  const Mat3 r2 = q_fore.normalized().toRotationMatrix();
  const Vec3 axis_a = r1 * flexion_axis_upper.normalized();
  const Vec3 rate_1 = r1 * gyr_upper_rad_s;
  const Vec3 p = r2 * pronation_axis_fore.normalized();
  const Vec3 rate_2 = r2 * gyr_fore_rad_s;
  double sin_d = 0.0, cos_d = 1.0;
  portable_sincos(state_.delta_rad, sin_d, cos_d);
  const Vec3 axis_b(cos_d * p.x() - sin_d * p.y(), sin_d * p.x() + cos_d * p.y(), p.z());
  const Vec3 turned_2(cos_d * rate_2.x() - sin_d * rate_2.y(), sin_d * rate_2.x() + cos_d * rate_2.y(), rate_2.z());
  const Vec3 w_rel = turned_2 - rate_1;

  // Every tick forgets; only informative samples add.
  state_.weight_sum *= forget_;
  state_.weighted_delta_sum *= forget_;
  const Vec3 normal = axis_a.cross(axis_b);
  const double s = axis_a.dot(axis_b);
  const double d2 = 1.0 - s * s;  // |a x R b|^2
  if (d2 > 0.05 * 0.05 && w_rel.norm() >= params_.gyro_gate_rad_s) {
    // d/d delta of Rz X is z x Rz X.
    const Vec3 d_axis_b(-axis_b.y(), axis_b.x(), 0.0);
    const Vec3 d_turned_2(-turned_2.y(), turned_2.x(), 0.0);
    const double num = w_rel.dot(normal);
    const double d_num = d_turned_2.dot(normal) + w_rel.dot(axis_a.cross(d_axis_b));
    const double d_s = axis_a.dot(d_axis_b);
    const double inv_len = 1.0 / std::sqrt(d2);
    const double residual = num * inv_len;
    const double slope = d_num * inv_len + num * s * d_s * inv_len * inv_len * inv_len;
    const double weight = slope * slope;
    if (weight > 1e-12) {
      const double max_step_rad = params_.max_step_deg * kRadPerDeg;
      const double step = std::clamp(-residual / slope, -max_step_rad, max_step_rad);
      state_.weight_sum += weight;
      state_.weighted_delta_sum += weight * (state_.delta_rad + step);
      ++state_.samples;
    }
  }
  state_.information_rad2_s2 = state_.weight_sum / horizon_samples_;
  state_.observable = state_.information_rad2_s2 >= params_.min_information_rad2_s2 && state_.weight_sum > 0.0;
  if (state_.observable) {
    const double estimate = state_.weighted_delta_sum / state_.weight_sum;
    if (std::isfinite(estimate)) state_.delta_rad = estimate;
    state_.rating = std::clamp(state_.information_rad2_s2 / (4.0 * params_.min_information_rad2_s2), 0.0, 1.0);
  } else {
    state_.rating = 0.0;  // delta held
  }

  if (state_.source == HeadingSource::magnetometer && state_.observable) {
    // A running mean at first, then the EMA: the first estimates after convergence are as
    // trustworthy as later ones, and must not be over-weighted.
    ++state_.baseline_samples;
    const double alpha = std::max(baseline_alpha_, 1.0 / static_cast<double>(state_.baseline_samples));
    state_.baseline_rad += alpha * (state_.delta_rad - state_.baseline_rad);
  }
  const double innovation_deg = std::abs(state_.reference_innovation_rad) * kDegPerRad;
  if (state_.source == HeadingSource::magnetometer) {
    if (state_.reference_ticks >= warmup_ticks_ && state_.baseline_samples >= hold_ticks_ &&
        innovation_deg > params_.switch_to_constraint_deg) {
      state_.source = HeadingSource::constraint;
      state_.agree_ticks = 0;
      state_.constraint_ticks = 0;
      ++state_.switches;
    }
  } else {
    state_.agree_ticks = innovation_deg < params_.switch_to_magnetometer_deg ? state_.agree_ticks + 1 : 0;
    ++state_.constraint_ticks;
    const bool timed_out = state_.constraint_ticks >= max_constraint_ticks_;
    if (timed_out) {
      state_.reanchor = true;  // the present mag-minus-gyro relation becomes the reference
      ++state_.timeouts;
    }
    if (state_.agree_ticks >= hold_ticks_ || timed_out) {
      state_.source = HeadingSource::magnetometer;
      state_.agree_ticks = 0;
      ++state_.switches;
    }
  }
}

}  // namespace elbowcal
