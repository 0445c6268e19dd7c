// Zero-pose detector (elbowcal/zero_pose.hpp).
#include "elbowcal/zero_pose.hpp"

#include "elbowcal/portable_math.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace elbowcal {

namespace {

// A quaternion input shorter or longer than this is not a (scaled) rotation: treat as bad.
constexpr double kMinQuatNorm = 0.5;
constexpr double kMaxQuatNorm = 2.0;

// Scalar reductions in a fixed order: Eigen's vectorised reductions sum in a different order from
// scalar builds (armhf has no double SIMD), which would change the zero pose's last bits.
inline double sq3(const Vec3& v) { return v(0) * v(0) + v(1) * v(1) + v(2) * v(2); }
inline double dot4(const Eigen::Vector4d& a, const Eigen::Vector4d& b) {
  return a(0) * b(0) + a(1) * b(1) + a(2) * b(2) + a(3) * b(3);
}
inline double norm4(const Eigen::Vector4d& a) { return std::sqrt(dot4(a, a)); }

// Twice the vector part of q (x) conj(m / |m|), signed to w >= 0: the rotation from the mean m to q
// in the frame q maps into (R(1<-2): IMU1), 2 sin(angle / 2) long. Scalar order (see sq3).
Vec3 drift_from(const Eigen::Vector4d& q, const Eigen::Vector4d& m) {
  const double inv = 1.0 / norm4(m);
  const double w = (q(0) * m(0) + q(1) * m(1) + q(2) * m(2) + q(3) * m(3)) * inv;
  Vec3 v((-q(0) * m(1) + q(1) * m(0) - q(2) * m(3) + q(3) * m(2)) * inv,
         (-q(0) * m(2) + q(2) * m(0) - q(3) * m(1) + q(1) * m(3)) * inv,
         (-q(0) * m(3) + q(3) * m(0) - q(1) * m(2) + q(2) * m(1)) * inv);
  return (w < 0.0 ? -2.0 : 2.0) * v;
}

// Squared distance of the drift d from what a bias's drift p can explain: the orientation filters let
// through between none and all of its tilt part and, separately, of its part about up (a unit
// vector; zero: p as one part). All vectors in the same frame [rad].
double unexplained_sq(const Vec3& d, const Vec3& p, const Vec3& up) {
  const double p_up = p(0) * up(0) + p(1) * up(1) + p(2) * up(2);
  const double d_up = d(0) * up(0) + d(1) * up(1) + d(2) * up(2);
  const Vec3 p_tilt = p - p_up * up;
  const Vec3 d_tilt = d - d_up * up;
  const double e_up = d_up - std::clamp(d_up, std::min(0.0, p_up), std::max(0.0, p_up));
  const double pp = sq3(p_tilt);
  const double share = pp > 0.0 ? std::clamp((d_tilt(0) * p_tilt(0) + d_tilt(1) * p_tilt(1) +
                                              d_tilt(2) * p_tilt(2)) / pp, 0.0, 1.0)
                                : 0.0;
  return e_up * e_up + sq3(d_tilt - share * p_tilt);
}

double positive_or(double value, double fallback) {
  return (std::isfinite(value) && value > 0.0) ? value : fallback;
}

uint32_t samples_in(double time_s, double rate_hz, uint32_t max_samples) {
  const double n = std::round(time_s * rate_hz);
  if (n >= static_cast<double>(max_samples)) return max_samples;
  if (n < 1.0) return 1U;
  return static_cast<uint32_t>(n);
}

}  // namespace

const char* to_string(StillCheck c) {
  switch (c) {
    case StillCheck::still: return "still";
    case StillCheck::bad_sample: return "bad_sample";
    case StillCheck::upper_rotating: return "upper_rotating";
    case StillCheck::fore_rotating: return "fore_rotating";
    case StillCheck::upper_acc_norm: return "upper_acc_norm";
    case StillCheck::fore_acc_norm: return "fore_acc_norm";
    case StillCheck::upper_acc_changing: return "upper_acc_changing";
    case StillCheck::fore_acc_changing: return "fore_acc_changing";
    case StillCheck::relative_rotation_changing: return "relative_rotation_changing";
    case StillCheck::joint_rotating: return "joint_rotating";
  }
  return "?";
}

const char* to_string(ZeroPoseEvent e) {
  switch (e) {
    case ZeroPoseEvent::none: return "none";
    case ZeroPoseEvent::captured: return "captured";
    case ZeroPoseEvent::refined: return "refined";
  }
  return "?";
}

ZeroPoseDetector::ZeroPoseDetector(const ZeroPoseParams& params) : params_(params) {
  const ZeroPoseParams defaults;
  params_.sample_rate_hz = positive_or(params_.sample_rate_hz, defaults.sample_rate_hz);
  params_.hold_time_s = positive_or(params_.hold_time_s, defaults.hold_time_s);
  params_.gyro_still_threshold_rad_s =
      positive_or(params_.gyro_still_threshold_rad_s, defaults.gyro_still_threshold_rad_s);
  params_.gyro_average_time_s = positive_or(params_.gyro_average_time_s, defaults.gyro_average_time_s);
  params_.gyro_spike_threshold_rad_s =
      positive_or(params_.gyro_spike_threshold_rad_s, defaults.gyro_spike_threshold_rad_s);
  params_.acc_deviation_threshold_m_s2 =
      positive_or(params_.acc_deviation_threshold_m_s2, defaults.acc_deviation_threshold_m_s2);
  params_.acc_norm_tolerance_m_s2 =
      positive_or(params_.acc_norm_tolerance_m_s2, defaults.acc_norm_tolerance_m_s2);
  params_.rotation_deviation_threshold_rad = positive_or(
      params_.rotation_deviation_threshold_rad, defaults.rotation_deviation_threshold_rad);
  params_.rotation_deviation_threshold_rad = std::min(params_.rotation_deviation_threshold_rad, kPi);
  if (!(std::isfinite(params_.gyro_bias_allowance_rad_s) && params_.gyro_bias_allowance_rad_s >= 0.0)) {
    params_.gyro_bias_allowance_rad_s = defaults.gyro_bias_allowance_rad_s;
  }
  params_.acc_tilt_threshold_rad = positive_or(params_.acc_tilt_threshold_rad, defaults.acc_tilt_threshold_rad);
  params_.acc_tilt_threshold_rad = std::min(params_.acc_tilt_threshold_rad, kPi);

  coeffs_.hold_samples =
      samples_in(params_.hold_time_s, params_.sample_rate_hz, kZeroPoseMaxHoldSamples);
  coeffs_.gyro_average_samples =
      samples_in(params_.gyro_average_time_s, params_.sample_rate_hz, kZeroPoseMaxGyroAverageSamples);
  coeffs_.gyro_threshold_sq = params_.gyro_still_threshold_rad_s * params_.gyro_still_threshold_rad_s;
  coeffs_.sample_period_s = 1.0 / params_.sample_rate_hz;
  coeffs_.rotation_drift_limit_sq = params_.acc_tilt_threshold_rad * params_.acc_tilt_threshold_rad;
  // Joint mode: w_r's constant part is -b1 + R b2. Each axis of b1 is within the allowance, but R b2
  // can put all of |b2| (up to sqrt(3) allowances) on one axis: 1 + sqrt(3) allowances per axis.
  constexpr double kSqrt3 = 1.7320508075688772;
  coeffs_.gyro_bias_limit_rad_s = (params_.joint_only ? 1.0 + kSqrt3 : 1.0) * params_.gyro_bias_allowance_rad_s +
                                  params_.gyro_still_threshold_rad_s;
  coeffs_.gyro_spike_threshold_sq =
      params_.gyro_spike_threshold_rad_s * params_.gyro_spike_threshold_rad_s;
  coeffs_.acc_deviation_threshold_sq =
      params_.acc_deviation_threshold_m_s2 * params_.acc_deviation_threshold_m_s2;
  const double acc_min = std::max(0.0, kGravity_m_s2 - params_.acc_norm_tolerance_m_s2);
  const double acc_max = kGravity_m_s2 + params_.acc_norm_tolerance_m_s2;
  coeffs_.acc_norm_min_sq = acc_min * acc_min;
  coeffs_.acc_norm_max_sq = acc_max * acc_max;
  double sin_unused = 0.0;
  double half_sin = 0.0;
  portable_sincos(0.5 * params_.rotation_deviation_threshold_rad, half_sin,
                  coeffs_.rotation_min_abs_dot);  // libm's cos differs across platforms
  coeffs_.rotation_max_chord_sq = 4.0 * half_sin * half_sin;
  portable_sincos(params_.acc_tilt_threshold_rad, sin_unused, coeffs_.acc_tilt_min_cos);
  portable_sincos(0.5 * params_.acc_tilt_threshold_rad, half_sin, coeffs_.rotation_drift_min_abs_dot);
  coeffs_.rotation_drift_max_chord_sq = 4.0 * half_sin * half_sin;
}

void ZeroPoseDetector::clear_run() {
  state_.window_head = 0;
  state_.window_count = 0;
  state_.q_sum.setZero();
  state_.acc_upper_sum_m_s2.setZero();
  state_.acc_fore_sum_m_s2.setZero();
  state_.gyr_upper_sum_rad_s.setZero();
  state_.gyr_fore_sum_rad_s.setZero();
  state_.run_start_acc_upper_sum_m_s2.setZero();
  state_.run_start_acc_fore_sum_m_s2.setZero();
  state_.run_start_q_sum.setZero();
  state_.run_start_rate_integral_sum_rad_s.setZero();
  state_.run_drift_transport_s.setZero();
  state_.run_start_drift_transport_sum_s.setZero();
  state_.run_gyr_upper_sum_rad_s.setZero();
  state_.run_gyr_fore_sum_rad_s.setZero();
  state_.run_samples = 0;
  state_.run_captured = false;
}

void ZeroPoseDetector::clear_gyro() {
  state_.gyro_head = 0;
  state_.gyro_count = 0;
  state_.gyro_upper_sum_rad_s.setZero();
  state_.gyro_fore_sum_rad_s.setZero();
  state_.short_acc_upper_sum_m_s2.setZero();
  state_.short_acc_fore_sum_m_s2.setZero();
}

void ZeroPoseDetector::push_gyro(const Vec3& gyr_upper, const Vec3& gyr_fore, const Vec3& acc_upper,
                                 const Vec3& acc_fore) {
  if (state_.gyro_count >= coeffs_.gyro_average_samples) {
    const ZeroPoseState::GyroSample& oldest = state_.gyro[state_.gyro_head];
    state_.gyro_upper_sum_rad_s -= oldest.upper_rad_s;
    state_.gyro_fore_sum_rad_s -= oldest.fore_rad_s;
    state_.short_acc_upper_sum_m_s2 -= oldest.acc_upper_m_s2;
    state_.short_acc_fore_sum_m_s2 -= oldest.acc_fore_m_s2;
    state_.gyro_head = (state_.gyro_head + 1) % kZeroPoseMaxGyroAverageSamples;
    --state_.gyro_count;
  }
  const uint32_t slot = (state_.gyro_head + state_.gyro_count) % kZeroPoseMaxGyroAverageSamples;
  state_.gyro[slot].upper_rad_s = gyr_upper;
  state_.gyro[slot].fore_rad_s = gyr_fore;
  state_.gyro[slot].acc_upper_m_s2 = acc_upper;
  state_.gyro[slot].acc_fore_m_s2 = acc_fore;
  ++state_.gyro_count;
  if (slot == 0) {
    // Once per pass over the ring, re-add the sums from scratch: the running add/subtract error
    // then stays bounded however long the device runs (amortised O(1)).
    state_.gyro_upper_sum_rad_s.setZero();
    state_.gyro_fore_sum_rad_s.setZero();
    state_.short_acc_upper_sum_m_s2.setZero();
    state_.short_acc_fore_sum_m_s2.setZero();
    for (uint32_t i = 0; i < state_.gyro_count; ++i) {
      const ZeroPoseState::GyroSample& g =
          state_.gyro[(state_.gyro_head + i) % kZeroPoseMaxGyroAverageSamples];
      state_.gyro_upper_sum_rad_s += g.upper_rad_s;
      state_.gyro_fore_sum_rad_s += g.fore_rad_s;
      state_.short_acc_upper_sum_m_s2 += g.acc_upper_m_s2;
      state_.short_acc_fore_sum_m_s2 += g.acc_fore_m_s2;
    }
  } else {
    state_.gyro_upper_sum_rad_s += gyr_upper;
    state_.gyro_fore_sum_rad_s += gyr_fore;
    state_.short_acc_upper_sum_m_s2 += acc_upper;
    state_.short_acc_fore_sum_m_s2 += acc_fore;
  }
}

void ZeroPoseDetector::request_rezero() {
  state_.rezero_pending = true;
  clear_run();  // the new zero must come from a still period that starts after the request
}

void ZeroPoseDetector::request_capture() { state_.capture_requested = true; }

void ZeroPoseDetector::set_gyro_bias_estimate(const Vec3& upper_rad_s, const Vec3& fore_rad_s) {
  if (!params_.joint_only || !upper_rad_s.allFinite() || !fore_rad_s.allFinite()) return;
  state_.bias_estimate_upper_rad_s = upper_rad_s;
  state_.bias_estimate_fore_rad_s = fore_rad_s;
  state_.bias_estimate_valid = true;
}

bool ZeroPoseDetector::gyro_bias_candidate(Vec3& upper_rad_s, Vec3& fore_rad_s) const {
  const uint32_t newest = coeffs_.gyro_average_samples;
  const uint32_t run = state_.run_samples;
  if (params_.joint_only || run < newest || run == std::numeric_limits<uint32_t>::max()) return false;
  if (run >= 2 * newest) {
    // The short ring holds exactly the run's newest samples here (see write_zero).
    const double settled = static_cast<double>(run - newest);
    upper_rad_s = (state_.run_gyr_upper_sum_rad_s - state_.gyro_upper_sum_rad_s) / settled;
    fore_rad_s = (state_.run_gyr_fore_sum_rad_s - state_.gyro_fore_sum_rad_s) / settled;
  } else {
    upper_rad_s = state_.run_gyr_upper_sum_rad_s / static_cast<double>(run);
    fore_rad_s = state_.run_gyr_fore_sum_rad_s / static_cast<double>(run);
  }
  return true;
}

void ZeroPoseDetector::reset() {
  clear_run();
  clear_gyro();
  state_.consecutive_bad_samples = 0;
  state_.has_zero = false;
  state_.rezero_pending = false;
  state_.capture_requested = false;
  state_.sample_index = 0;
  state_.zero = ZeroPose{};
  state_.bias_estimate_upper_rad_s.setZero();
  state_.bias_estimate_fore_rad_s.setZero();
  state_.bias_estimate_valid = false;
}

bool ZeroPoseDetector::gyro_changing(const Vec3& gyr, const Vec3& short_sum, const Vec3& window_sum) const {
  // The bias candidate is the still window's mean gyro, or the short average before a window exists.
  const Vec3 short_mean = short_sum * (1.0 / static_cast<double>(state_.gyro_count));
  const Vec3 bias = state_.window_count > 0 ? Vec3(window_sum * (1.0 / static_cast<double>(state_.window_count)))
                                            : short_mean;
  const double limit = coeffs_.gyro_bias_limit_rad_s;
  if (std::fabs(bias(0)) > limit || std::fabs(bias(1)) > limit || std::fabs(bias(2)) > limit) return true;
  return sq3(gyr - bias) > coeffs_.gyro_spike_threshold_sq || sq3(short_mean - bias) > coeffs_.gyro_threshold_sq;
}

bool ZeroPoseDetector::acc_tilted(const Vec3& short_sum, const Vec3& run_start_sum) const {
  // Only once the short average holds nothing but this run's samples.
  if (state_.run_samples < coeffs_.gyro_average_samples) return false;
  const double norms = std::sqrt(sq3(short_sum) * sq3(run_start_sum));
  const double dot = short_sum(0) * run_start_sum(0) + short_sum(1) * run_start_sum(1) +
                     short_sum(2) * run_start_sum(2);  // scalar order (see sq3)
  return !(dot >= coeffs_.acc_tilt_min_cos * norms);
}

StillCheck ZeroPoseDetector::classify(const Vec3& gyr_upper, const Vec3& acc_upper,
                                      const Vec3& gyr_fore, const Vec3& acc_fore,
                                      const Eigen::Vector4d& q) const {
  // The sample is already in the short ring (gyro_count >= 1).
  if (gyro_changing(gyr_upper, state_.gyro_upper_sum_rad_s, state_.gyr_upper_sum_rad_s)) {
    return StillCheck::upper_rotating;
  }
  if (gyro_changing(gyr_fore, state_.gyro_fore_sum_rad_s, state_.gyr_fore_sum_rad_s)) {
    return StillCheck::fore_rotating;
  }
  const double acc_upper_sq = sq3(acc_upper);
  if (acc_upper_sq < coeffs_.acc_norm_min_sq || acc_upper_sq > coeffs_.acc_norm_max_sq) {
    return StillCheck::upper_acc_norm;
  }
  const double acc_fore_sq = sq3(acc_fore);
  if (acc_fore_sq < coeffs_.acc_norm_min_sq || acc_fore_sq > coeffs_.acc_norm_max_sq) {
    return StillCheck::fore_acc_norm;
  }
  if (state_.window_count == 0) return StillCheck::still;
  const double inv_count = 1.0 / static_cast<double>(state_.window_count);
  if (sq3(acc_upper - state_.acc_upper_sum_m_s2 * inv_count) > coeffs_.acc_deviation_threshold_sq ||
      acc_tilted(state_.short_acc_upper_sum_m_s2, state_.run_start_acc_upper_sum_m_s2)) {
    return StillCheck::upper_acc_changing;
  }
  if (sq3(acc_fore - state_.acc_fore_sum_m_s2 * inv_count) > coeffs_.acc_deviation_threshold_sq ||
      acc_tilted(state_.short_acc_fore_sum_m_s2, state_.run_start_acc_fore_sum_m_s2)) {
    return StillCheck::fore_acc_changing;
  }
  return rotation_moved(q, Vec3::Zero()) ? StillCheck::relative_rotation_changing : StillCheck::still;
}

bool ZeroPoseDetector::rotation_moved(const Eigen::Vector4d& q, const Vec3& relative_rate) const {
  // |q . mean| = cos(angle/2) between the two rotations; the aligned window sum is never near zero.
  const double sum_norm = norm4(state_.q_sum);
  const bool off_window = !(std::fabs(dot4(q, state_.q_sum)) >= coeffs_.rotation_min_abs_dot * sum_norm);
  bool off_start = false;
  if (params_.joint_only && state_.run_samples >= coeffs_.gyro_average_samples) {
    const double start_norm = norm4(state_.run_start_q_sum);
    off_start = !(std::fabs(dot4(q, state_.run_start_q_sum)) >= coeffs_.rotation_drift_min_abs_dot * start_norm);
  }
  if (!off_window && !off_start) return false;
  if (!params_.joint_only || !state_.bias_estimate_valid) return true;
  // Joint mode with a bias estimate: with the joint still, the filters' R(1<-2) drifts at up to
  // b_r = -b1 + R b2 (frame IMU1); their accelerometer (and magnetometer) corrections pull back part
  // of it. A drift beyond a limit is the bias's only if it is within what b_r explains, and (since
  // the run's start) the gyros less the bias see no turn of the joint beyond the limit.
  const Vec3 bias_rate_rad_s = Vec3(Quat(q(0), q(1), q(2), q(3)) * state_.bias_estimate_fore_rad_s) -
                               state_.bias_estimate_upper_rad_s;
  const double up_norm = std::sqrt(sq3(state_.short_acc_upper_sum_m_s2));
  const Vec3 up = up_norm > 0.0 ? Vec3(state_.short_acc_upper_sum_m_s2 / up_norm) : Vec3::Zero();
  if (off_window) {
    // The window's mean is that of its samples' times: (count + 1) / 2 samples before this one.
    const double age_s = 0.5 * static_cast<double>(state_.window_count + 1) * coeffs_.sample_period_s;
    if (unexplained_sq(drift_from(q, state_.q_sum), bias_rate_rad_s * age_s, up) >
        coeffs_.rotation_max_chord_sq) {
      return true;
    }
  }
  if (!off_start) return false;
  // Since the run's first gyro_average_samples samples: in IMU1's frame, the bias drift of a still
  // joint is b_r integrated in the earth frame (it is each filter's own error that stays put in the
  // earth frame, P' = b_r - w1 x P), so P = M b_r with M' = I - [w1]x M from the run's start; the
  // drift since the reference is (M - mean M over the first samples) b_r, this sample's step
  // counted as dt I.
  const double n = static_cast<double>(coeffs_.gyro_average_samples);
  const Mat3& m = state_.run_drift_transport_s;
  const Mat3& m_start = state_.run_start_drift_transport_sum_s;
  Vec3 bias_drift_rad = Vec3::Zero();
  for (int r = 0; r < 3; ++r) {
    double sum = 0.0;
    for (int c = 0; c < 3; ++c) {
      const double since = m(r, c) - m_start(r, c) * (1.0 / n) + (r == c ? coeffs_.sample_period_s : 0.0);
      sum += since * bias_rate_rad_s(c);
    }
    bias_drift_rad(r) = sum;
  }
  if (unexplained_sq(drift_from(q, state_.run_start_q_sum), bias_drift_rad, up) > coeffs_.rotation_drift_max_chord_sq) {
    return true;
  }
  // The joint's turn as the gyros see it: the integral of w_r - b_r since then.
  const Vec3 turn_rad = (state_.run_gyr_upper_sum_rad_s + relative_rate -
                         state_.run_start_rate_integral_sum_rad_s * (1.0 / n)) * coeffs_.sample_period_s -
                        bias_drift_rad;
  return sq3(turn_rad) > coeffs_.rotation_drift_limit_sq;
}

StillCheck ZeroPoseDetector::classify_joint(const Vec3& relative_rate, const Eigen::Vector4d& q) const {
  // The sample is already in the short ring, as the upper slot (the fore slot holds zeros).
  if (gyro_changing(relative_rate, state_.gyro_upper_sum_rad_s, state_.gyr_upper_sum_rad_s)) {
    return StillCheck::joint_rotating;
  }
  if (state_.window_count == 0) return StillCheck::still;
  return rotation_moved(q, relative_rate) ? StillCheck::relative_rotation_changing : StillCheck::still;
}

void ZeroPoseDetector::push_still(const Eigen::Vector4d& q, const Vec3& acc_upper,
                                  const Vec3& acc_fore, const Vec3& gyr_upper, const Vec3& gyr_fore,
                                  const Vec3& upper_rate_rad_s) {
  if (params_.joint_only) {
    // M <- M + (I - [w1]x M) dt: the bias drift's transport, as IMU1 turns (see rotation_moved).
    Mat3& m = state_.run_drift_transport_s;
    const Mat3 prev = m;
    const double dt = coeffs_.sample_period_s;
    for (int c = 0; c < 3; ++c) {
      const double x = prev(0, c);
      const double y = prev(1, c);
      const double z = prev(2, c);
      const Vec3& w = upper_rate_rad_s;
      m(0, c) = x - (w(1) * z - w(2) * y) * dt;
      m(1, c) = y - (w(2) * x - w(0) * z) * dt;
      m(2, c) = z - (w(0) * y - w(1) * x) * dt;
      m(c, c) += dt;
    }
    if (state_.run_samples < coeffs_.gyro_average_samples) state_.run_start_drift_transport_sum_s += m;
  }
  if (state_.run_samples < coeffs_.gyro_average_samples) {
    state_.run_start_acc_upper_sum_m_s2 += acc_upper;
    state_.run_start_acc_fore_sum_m_s2 += acc_fore;
  }
  state_.run_gyr_upper_sum_rad_s += gyr_upper;
  state_.run_gyr_fore_sum_rad_s += gyr_fore;
  // Joint mode: gyr_upper is w_r, and its run sum (times the sample period) its integral so far.
  if (state_.run_samples < coeffs_.gyro_average_samples) {
    state_.run_start_rate_integral_sum_rad_s += state_.run_gyr_upper_sum_rad_s;
  }
  // q and -q are the same rotation: align to the window before summing, or the mean cancels.
  const Eigen::Vector4d aligned = (state_.window_count > 0 && dot4(q, state_.q_sum) < 0.0) ? -q : q;
  if (state_.run_samples < coeffs_.gyro_average_samples) state_.run_start_q_sum += aligned;
  if (state_.window_count >= coeffs_.hold_samples) {
    const ZeroPoseState::StillSample& oldest = state_.window[state_.window_head];
    state_.q_sum -= oldest.q_wxyz;
    state_.acc_upper_sum_m_s2 -= oldest.acc_upper_m_s2;
    state_.acc_fore_sum_m_s2 -= oldest.acc_fore_m_s2;
    state_.gyr_upper_sum_rad_s -= oldest.gyr_upper_rad_s;
    state_.gyr_fore_sum_rad_s -= oldest.gyr_fore_rad_s;
    state_.window_head = (state_.window_head + 1) % kZeroPoseMaxHoldSamples;
    --state_.window_count;
  }
  const uint32_t slot = (state_.window_head + state_.window_count) % kZeroPoseMaxHoldSamples;
  ZeroPoseState::StillSample& s = state_.window[slot];
  s.q_wxyz = aligned;
  s.acc_upper_m_s2 = acc_upper;
  s.acc_fore_m_s2 = acc_fore;
  s.gyr_upper_rad_s = gyr_upper;
  s.gyr_fore_rad_s = gyr_fore;
  ++state_.window_count;
  if (slot == 0) {
    // Bounded rounding however long the run (see push_gyro).
    state_.q_sum.setZero();
    state_.acc_upper_sum_m_s2.setZero();
    state_.acc_fore_sum_m_s2.setZero();
    state_.gyr_upper_sum_rad_s.setZero();
    state_.gyr_fore_sum_rad_s.setZero();
    for (uint32_t i = 0; i < state_.window_count; ++i) {
      const ZeroPoseState::StillSample& w =
          state_.window[(state_.window_head + i) % kZeroPoseMaxHoldSamples];
      state_.q_sum += w.q_wxyz;
      state_.acc_upper_sum_m_s2 += w.acc_upper_m_s2;
      state_.acc_fore_sum_m_s2 += w.acc_fore_m_s2;
      state_.gyr_upper_sum_rad_s += w.gyr_upper_rad_s;
      state_.gyr_fore_sum_rad_s += w.gyr_fore_rad_s;
    }
  } else {
    state_.q_sum += aligned;
    state_.acc_upper_sum_m_s2 += acc_upper;
    state_.acc_fore_sum_m_s2 += acc_fore;
    state_.gyr_upper_sum_rad_s += gyr_upper;
    state_.gyr_fore_sum_rad_s += gyr_fore;
  }
  if (state_.run_samples < std::numeric_limits<uint32_t>::max()) ++state_.run_samples;
}

void ZeroPoseDetector::write_zero() {
  // Once the window holds twice the short average, its newest gyro_average_time_s is left out: a
  // motion's slow start can pass the still test for a moment, and the zero must not follow it.
  Eigen::Vector4d q_sum = state_.q_sum;
  Vec3 acc_upper_sum = state_.acc_upper_sum_m_s2;
  Vec3 acc_fore_sum = state_.acc_fore_sum_m_s2;
  uint32_t used = state_.window_count;
  const uint32_t newest = coeffs_.gyro_average_samples;
  if (state_.window_count >= 2 * newest) {
    for (uint32_t i = 0; i < newest; ++i) {
      const ZeroPoseState::StillSample& w =
          state_.window[(state_.window_head + state_.window_count - 1 - i) % kZeroPoseMaxHoldSamples];
      q_sum -= w.q_wxyz;
      acc_upper_sum -= w.acc_upper_m_s2;
      acc_fore_sum -= w.acc_fore_m_s2;
    }
    used -= newest;
  }
  const double n = static_cast<double>(used);
  const double sum_norm = norm4(q_sum);
  if (!(sum_norm > 0.0) || !std::isfinite(sum_norm)) return;  // unreachable for aligned samples
  Eigen::Vector4d mean = q_sum / sum_norm;
  if (mean(0) < 0.0) mean = -mean;
  ZeroPose& z = state_.zero;
  z.q_upper_from_fore = Quat(mean(0), mean(1), mean(2), mean(3));
  z.r_upper_from_fore = z.q_upper_from_fore.toRotationMatrix();
  const Vec3 acc_upper = acc_upper_sum / n;
  const Vec3 acc_fore = acc_fore_sum / n;
  z.acc_norm_upper_m_s2 = std::sqrt(sq3(acc_upper));
  z.acc_norm_fore_m_s2 = std::sqrt(sq3(acc_fore));
  if (z.acc_norm_upper_m_s2 > 0.0) z.acc_dir_upper = acc_upper / z.acc_norm_upper_m_s2;
  if (z.acc_norm_fore_m_s2 > 0.0) z.acc_dir_fore = acc_fore / z.acc_norm_fore_m_s2;
  // |sum q| / n is the mean of cos(angle_i / 2) about the mean; cos(x/2) ~ 1 - x^2/8.
  z.rotation_spread_rad = std::sqrt(std::max(0.0, 8.0 * (1.0 - sum_norm / n)));
  z.gyro_bias_valid = !params_.joint_only;
  if (params_.joint_only) {
    z.gyro_bias_upper_rad_s.setZero();
    z.gyro_bias_fore_rad_s.setZero();
  } else if (state_.run_samples > newest && state_.run_samples < std::numeric_limits<uint32_t>::max()) {
    // The short ring holds exactly the run's newest samples here.
    const double settled = static_cast<double>(state_.run_samples - newest);
    z.gyro_bias_upper_rad_s = (state_.run_gyr_upper_sum_rad_s - state_.gyro_upper_sum_rad_s) / settled;
    z.gyro_bias_fore_rad_s = (state_.run_gyr_fore_sum_rad_s - state_.gyro_fore_sum_rad_s) / settled;
  } else {
    const double all = static_cast<double>(state_.window_count);
    z.gyro_bias_upper_rad_s = state_.gyr_upper_sum_rad_s / all;
    z.gyro_bias_fore_rad_s = state_.gyr_fore_sum_rad_s / all;
  }
  z.samples = used;
  z.last_sample_index = state_.sample_index - 1 - (state_.window_count - used);
}

ZeroPoseStatus ZeroPoseDetector::make_status(StillCheck check, ZeroPoseEvent event) const {
  ZeroPoseStatus s;
  s.check = check;
  s.event = event;
  s.window_samples = state_.window_count;
  s.run_samples = state_.run_samples;
  s.has_zero = state_.has_zero;
  s.rezero_pending = state_.rezero_pending;
  return s;
}

ZeroPoseStatus ZeroPoseDetector::update(const Vec3& gyr_upper_rad_s, const Vec3& acc_upper_m_s2,
                                        const Vec3& gyr_fore_rad_s, const Vec3& acc_fore_m_s2,
                                        const Quat& q_upper_from_fore) {
  ++state_.sample_index;
  Eigen::Vector4d q(q_upper_from_fore.w(), q_upper_from_fore.x(), q_upper_from_fore.y(),
                    q_upper_from_fore.z());
  const double q_norm = norm4(q);
  const bool finite = gyr_upper_rad_s.allFinite() && acc_upper_m_s2.allFinite() &&
                      gyr_fore_rad_s.allFinite() && acc_fore_m_s2.allFinite() && q.allFinite();
  if (!finite || !(q_norm >= kMinQuatNorm && q_norm <= kMaxQuatNorm)) {
    // Skipped: neither counted nor averaged. A long gap restarts the run.
    if (state_.consecutive_bad_samples < std::numeric_limits<uint32_t>::max()) {
      ++state_.consecutive_bad_samples;
    }
    if (state_.consecutive_bad_samples > params_.max_consecutive_bad_samples) {
      clear_run();
      clear_gyro();  // the gap may hide a motion: average afresh
    }
    return make_status(StillCheck::bad_sample, ZeroPoseEvent::none);
  }
  state_.consecutive_bad_samples = 0;
  q /= q_norm;
  // Joint mode: the gyro rings and sums carry w_r = -w1 + R(1<-2) w2 in the upper slot.
  const Vec3 relative_rate =
      params_.joint_only ? Vec3(Quat(q(0), q(1), q(2), q(3)) * gyr_fore_rad_s - gyr_upper_rad_s) : Vec3::Zero();
  const Vec3& gyr_upper = params_.joint_only ? relative_rate : gyr_upper_rad_s;
  const Vec3 gyr_fore = params_.joint_only ? Vec3::Zero() : gyr_fore_rad_s;
  push_gyro(gyr_upper, gyr_fore, acc_upper_m_s2, acc_fore_m_s2);

  const StillCheck check = params_.joint_only ? classify_joint(relative_rate, q)
                                              : classify(gyr_upper_rad_s, acc_upper_m_s2, gyr_fore_rad_s, acc_fore_m_s2, q);
  const bool still_by_itself = check == StillCheck::still || check == StillCheck::upper_acc_changing ||
                               check == StillCheck::fore_acc_changing ||
                               check == StillCheck::relative_rotation_changing;
  // Still by itself but not like the window: a new run starts with this sample. Not still: the run
  // ends, unless a capture was requested, which then takes this sample alone.
  if (check != StillCheck::still) clear_run();
  if (still_by_itself || state_.capture_requested) {
    push_still(q, acc_upper_m_s2, acc_fore_m_s2, gyr_upper, gyr_fore, gyr_upper_rad_s);
  }
  return make_status(check, capture_or_refine());
}

ZeroPoseEvent ZeroPoseDetector::capture_or_refine() {
  if (state_.capture_requested) {
    state_.capture_requested = false;
    return capture();
  }
  if (state_.window_count < coeffs_.hold_samples) return ZeroPoseEvent::none;
  if (!state_.run_captured && params_.automatic_capture && (!state_.has_zero || state_.rezero_pending)) {
    return capture();
  }
  if (state_.run_captured && params_.refine_while_still) {
    write_zero();
    return ZeroPoseEvent::refined;
  }
  return ZeroPoseEvent::none;
}

ZeroPoseEvent ZeroPoseDetector::capture() {
  write_zero();
  state_.has_zero = true;
  state_.rezero_pending = false;
  state_.run_captured = true;
  return ZeroPoseEvent::captured;
}

ZeroPoseStatus ZeroPoseDetector::update(const Vec3& gyr_upper_rad_s, const Vec3& acc_upper_m_s2,
                                        const Vec3& gyr_fore_rad_s, const Vec3& acc_fore_m_s2,
                                        const Mat3& r_upper_from_fore) {
  // A non-finite matrix yields a non-finite quaternion, which the main overload rejects.
  const Quat q(r_upper_from_fore);
  return update(gyr_upper_rad_s, acc_upper_m_s2, gyr_fore_rad_s, acc_fore_m_s2, q);
}

ZeroPoseStatus ZeroPoseDetector::update(const PairedSample& sample, const Quat& q_upper_from_fore) {
  return update(sample.upper.gyr_rad_s, sample.upper.acc_m_s2, sample.fore.gyr_rad_s,
                sample.fore.acc_m_s2, q_upper_from_fore);
}

}  // namespace elbowcal
