// Single-axis fit (elbowcal/single_axis_fit.hpp).
#include "elbowcal/single_axis_fit.hpp"

#include <algorithm>
#include <cmath>

#include "elbowcal/elbow_angles.hpp"  // rotation_about
#include "elbowcal/portable_math.hpp"

namespace elbowcal {

namespace {

constexpr int kPowerIterations = 12;
constexpr double kFineStepRad = 1.0 * kRadPerDeg;

// Scalar arithmetic in a fixed order: Eigen may vectorise reductions differently per platform.
double dot3(const Vec3& a, const Vec3& b) { return a(0) * b(0) + a(1) * b(1) + a(2) * b(2); }
Vec3 times(const Mat3& m, const Vec3& v) {
  return Vec3(m(0, 0) * v(0) + m(0, 1) * v(1) + m(0, 2) * v(2), m(1, 0) * v(0) + m(1, 1) * v(1) + m(1, 2) * v(2),
              m(2, 0) * v(0) + m(2, 1) * v(1) + m(2, 2) * v(2));
}
Mat3 outer(const Vec3& a, const Vec3& b) {
  Mat3 m;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) m(i, j) = a(i) * b(j);
  }
  return m;
}
Mat3 transposed_times(const Mat3& r, const Mat3& m) {  // r^T m
  Mat3 out;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) out(i, j) = r(0, i) * m(0, j) + r(1, i) * m(1, j) + r(2, i) * m(2, j);
  }
  return out;
}
int samples_in(double time_s, double rate_hz, int lo, int hi) {
  const double n = std::round(time_s * rate_hz);
  if (!(n >= lo)) return lo;
  if (n >= hi) return hi;
  return static_cast<int>(n);
}

}  // namespace

SingleAxisFit::SingleAxisFit(const SingleAxisFitParams& params) : params_(params) {
  const SingleAxisFitParams defaults;
  if (!(std::isfinite(params_.sample_rate_hz) && params_.sample_rate_hz > 0.0)) {
    params_.sample_rate_hz = defaults.sample_rate_hz;
  }
  if (!(params_.max_energy_ratio >= 1.0)) params_.max_energy_ratio = defaults.max_energy_ratio;
  const double rate = params_.sample_rate_hz;
  coeffs_.window_samples = samples_in(params_.window_s, rate, 16, kSingleAxisMaxSamples);
  coeffs_.min_samples = std::min(coeffs_.window_samples, samples_in(params_.min_window_s, rate, 16, kSingleAxisMaxSamples));
  coeffs_.hold_ticks = samples_in(params_.converged_hold_s, rate, 1, 1 << 20);
  coeffs_.search_interval_ticks = samples_in(params_.search_interval_s, rate, 1, 1 << 20);
  double s = 0.0;
  portable_sincos(params_.max_axis_change_deg * kRadPerDeg, s, coeffs_.max_axis_change_cos);
  for (int i = 0; i < 36; ++i) portable_sincos((-180.0 + 10.0 * i) * kRadPerDeg, coeffs_.grid_sin[i], coeffs_.grid_cos[i]);
  for (int i = 0; i < 11; ++i) portable_sincos((i - 5) * kFineStepRad, coeffs_.fine_sin[i], coeffs_.fine_cos[i]);
}

void SingleAxisFit::reset() { state_ = SingleAxisFitState{}; }

void SingleAxisFit::add(const SingleAxisParts& x, double sign) {
  SingleAxisMoments& m = state_.sums;
  m.pp += sign * outer(x.p, x.p);
  m.qq += sign * outer(x.q, x.q);
  m.rr += sign * outer(x.r, x.r);
  m.pq += sign * outer(x.p, x.q);
  m.pr += sign * outer(x.p, x.r);
  m.qr += sign * outer(x.q, x.r);
}

void SingleAxisFit::recompute_sums() {
  state_.sums = SingleAxisMoments{};
  for (int i = 0; i < state_.count; ++i) add(state_.ring[(state_.head + i) % kSingleAxisMaxSamples], 1.0);
}

void SingleAxisFit::push(const Vec3& gyr_upper_rad_s, const Vec3& gyr_fore_rad_s, const Quat& q_upper,
                         const Quat& q_fore) {
  if (!gyr_upper_rad_s.allFinite() || !gyr_fore_rad_s.allFinite() || !q_upper.coeffs().allFinite() ||
      !q_fore.coeffs().allFinite()) {
    return;
  }
  const Mat3 r1 = q_upper.toRotationMatrix();
  const Vec3 w2e = times(q_fore.toRotationMatrix(), gyr_fore_rad_s);
  const Mat3 r1t = r1.transpose();
  SingleAxisParts x;
  x.p = -gyr_upper_rad_s + times(r1t, Vec3(0.0, 0.0, w2e(2)));
  x.q = times(r1t, Vec3(w2e(0), w2e(1), 0.0));
  x.r = times(r1t, Vec3(-w2e(1), w2e(0), 0.0));
  if (state_.count >= coeffs_.window_samples) {
    add(state_.ring[state_.head], -1.0);
    state_.head = (state_.head + 1) % kSingleAxisMaxSamples;
    --state_.count;
  }
  const int slot = (state_.head + state_.count) % kSingleAxisMaxSamples;
  state_.ring[slot] = x;
  ++state_.count;
  if (slot == 0) {
    recompute_sums();  // bounded rounding however long it runs (amortised O(1))
  } else {
    add(x, 1.0);
  }
}

Mat3 SingleAxisFit::moment(double c, double s) const {
  const SingleAxisMoments& m = state_.sums;
  const Mat3 cross = c * m.pq + s * m.pr;  // sum p (c q + s r)^T
  const Mat3 qr = c * s * m.qr;
  return m.pp + cross + cross.transpose() + (c * c) * m.qq + (s * s) * m.rr + qr + qr.transpose();
}

double SingleAxisFit::residual(double c, double s, Vec3& axis) const {
  const Mat3 m = moment(c, s);
  Vec3 v = axis;
  for (int k = 0; k < kPowerIterations; ++k) {
    const Vec3 w = times(m, v);
    const double n = std::sqrt(dot3(w, w));
    if (!(n > 0.0)) break;
    v = w / n;
  }
  axis = v;
  const double along = dot3(v, times(m, v));
  return std::max(0.0, m(0, 0) + m(1, 1) + m(2, 2) - along);
}

SingleAxisFit::EnergyTerms SingleAxisFit::energy_terms() const {
  // trace(M(delta)) = tr pp + 2 c tr pq + 2 s tr pr + c^2 tr qq + s^2 tr rr + 2 c s tr qr.
  const SingleAxisMoments& m = state_.sums;
  const auto tr = [](const Mat3& a) { return a(0, 0) + a(1, 1) + a(2, 2); };
  return EnergyTerms{tr(m.pp), tr(m.pq), tr(m.pr), tr(m.qq), tr(m.rr), tr(m.qr)};
}

double SingleAxisFit::EnergyTerms::at(double c, double s) const {
  return pp + 2.0 * (c * pq + s * pr + c * s * qr) + c * c * qq + s * s * rr;
}

double SingleAxisFit::search_delta(Vec3& axis, double& min_energy) const {
  // Candidates: the grid headings whose energy is near the least; the common turn of both segments
  // adds energy at every other heading. Among them the coarse best, then 1 deg steps about it, then
  // a parabola through the best three.
  const EnergyTerms terms = energy_terms();
  std::array<double, 36> energies{};
  min_energy = 0.0;
  for (int i = 0; i < 36; ++i) {
    energies[i] = terms.at(coeffs_.grid_cos[i], coeffs_.grid_sin[i]);
    if (i == 0 || energies[i] < min_energy) min_energy = energies[i];
  }
  const double energy_limit = std::max(min_energy, params_.max_energy_ratio * min_energy);
  int best = -1;
  double best_cost = 0.0;
  Vec3 best_axis = axis;
  for (int i = 0; i < 36; ++i) {
    if (energies[i] > energy_limit) continue;
    Vec3 a = axis;
    const double cost = residual(coeffs_.grid_cos[i], coeffs_.grid_sin[i], a);
    if (best < 0 || cost < best_cost) {
      best = i;
      best_cost = cost;
      best_axis = a;
    }
  }
  const double c0 = coeffs_.grid_cos[best], s0 = coeffs_.grid_sin[best];
  std::array<double, 11> fine{};
  int fine_best = 5;
  for (int j = 0; j < 11; ++j) {
    Vec3 a = best_axis;
    fine[j] = residual(c0 * coeffs_.fine_cos[j] - s0 * coeffs_.fine_sin[j],
                       s0 * coeffs_.fine_cos[j] + c0 * coeffs_.fine_sin[j], a);
    if (fine[j] < fine[fine_best]) fine_best = j;
  }
  double offset = (fine_best - 5) * kFineStepRad;
  if (fine_best > 0 && fine_best < 10) {
    const double lo = fine[fine_best - 1], mid = fine[fine_best], hi = fine[fine_best + 1];
    const double curvature = lo - 2.0 * mid + hi;
    if (curvature > 0.0) offset += 0.5 * (lo - hi) / curvature * kFineStepRad;
  }
  axis = best_axis;
  return wrap_pi((-180.0 + 10.0 * best) * kRadPerDeg + offset);
}

double SingleAxisFit::refine_delta(double delta, Vec3& axis) const {
  // A parabola through delta - 1 deg, delta, delta + 1 deg, its step clamped to one grid spacing.
  double s = 0.0, c = 1.0;
  portable_sincos(delta, s, c);
  const double cs = coeffs_.fine_cos[6], sn = coeffs_.fine_sin[6];  // +1 deg
  Vec3 a = axis;
  const double mid = residual(c, s, a);
  Vec3 b = axis;
  const double lo = residual(c * cs + s * sn, s * cs - c * sn, b);
  Vec3 d = axis;
  const double hi = residual(c * cs - s * sn, s * cs + c * sn, d);
  axis = a;
  const double curvature = lo - 2.0 * mid + hi;
  if (!(curvature > 0.0)) return delta;
  const double step = std::clamp(0.5 * (lo - hi) / curvature, -1.0, 1.0) * kFineStepRad;
  return wrap_pi(delta + step);
}

void SingleAxisFit::fit() {
  if (state_.count < coeffs_.min_samples) {
    state_.has_fit = false;
    state_.converged = false;
    state_.good_ticks = 0;
    return;
  }
  const Vec3 previous = state_.axis_upper;
  Vec3 axis = state_.has_fit ? previous : Vec3(1.0, 1.0, 1.0).normalized();
  double delta = 0.0;
  if (params_.estimate_heading) {
    if (!state_.has_fit || ++state_.ticks_since_search >= coeffs_.search_interval_ticks) {
      delta = search_delta(axis, state_.min_energy);
      state_.ticks_since_search = 0;
    } else {
      delta = refine_delta(state_.delta_rad, axis);
    }
  }
  double s = 0.0, c = 1.0;
  portable_sincos(delta, s, c);
  const double off_axis = residual(c, s, axis);
  const Mat3 m = moment(c, s);
  const double along = std::max(0.0, dot3(axis, times(m, axis)));
  if (state_.has_fit && dot3(axis, previous) < 0.0) axis = -axis;  // sign continuity
  const double n = static_cast<double>(state_.count);

  state_.axis_upper = axis;
  state_.delta_rad = delta;
  state_.delta_cos = c;
  state_.delta_sin = s;
  state_.rms_rate_rad_s = std::sqrt(along / n);
  state_.residual_ratio = along > 0.0 ? std::sqrt(off_axis / along) : 1.0;
  state_.has_fit = true;
  const bool fits = state_.rms_rate_rad_s >= params_.min_rate_rad_s &&
                    state_.residual_ratio <= params_.max_residual_ratio;
  if (!fits) {
    state_.good_ticks = 0;
  } else if (state_.good_ticks == 0 || std::abs(dot3(axis, state_.streak_axis)) < coeffs_.max_axis_change_cos ||
             std::abs(wrap_pi(delta - state_.streak_delta_rad)) > params_.max_delta_change_deg * kRadPerDeg) {
    state_.streak_axis = axis;  // a new streak starts here
    state_.streak_delta_rad = delta;
    state_.good_ticks = 1;
  } else {
    state_.good_ticks = std::min(state_.good_ticks + 1, 1 << 20);
  }
  // Once converged it stays while the motion is one-dimensional; it ends when it no longer is.
  if (state_.good_ticks >= coeffs_.hold_ticks) state_.converged = true;
  if (state_.residual_ratio > params_.max_residual_ratio) state_.converged = false;
}

Mat3 SingleAxisFit::upper_from_fore(const Quat& q_upper, const Quat& q_fore) const {
  const Mat3 turn = rotation_about(Vec3::UnitZ(), state_.delta_cos, state_.delta_sin);
  return transposed_times(q_upper.toRotationMatrix(), turn * q_fore.toRotationMatrix());
}

double SingleAxisFit::angle_rad(const Mat3& now, const Mat3& zero_raw, const Vec3& zero_up_upper,
                                bool in_fore_frame) const {
  const Mat3 zero = rotation_about(zero_up_upper, state_.delta_cos, state_.delta_sin) * zero_raw;
  const Quat d(in_fore_frame ? Mat3(zero.transpose() * now) : Mat3(now * zero.transpose()));
  const Vec3 axis = in_fore_frame ? Vec3(now.transpose() * state_.axis_upper) : state_.axis_upper;
  const double along = d.x() * axis(0) + d.y() * axis(1) + d.z() * axis(2);
  return wrap_pi(2.0 * portable_atan2(along, d.w()));
}

}  // namespace elbowcal
