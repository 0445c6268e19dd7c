// LeverArmCompensator: removes the acceleration of a sensor's rotation about a nearby centre from
// its accelerometer before the orientation filter sees it.
//
// A sensor at o (sensor frame, from the centre to the sensor) on a segment turning at w measures
//   f = R^T (a_c + g z) + K(w, dw/dt) o,   K = [w]x^2 + [dw/dt]x,
// a_c the centre's acceleration. The forearm turns about the elbow at several rad/s (at double
// speed on the simulator the term is 20 m/s^2 RMS at the forearm IMU), and its centripetal part
// [w]x^2 o has a mean that no low-pass removes: in the filter's inclination correction it became a
// tilt error of 1.8-3.5 deg in the first seconds of motion (docs/filter.md). The elbow itself moves
// slowly, so o is the least-squares solution of K o = f - R^T g z over the motion so far, with R
// the filter's current orientation: 3 unknowns, normal equations accumulated per sample with a
// long forgetting time; the compensated sample is f - K o. Rates are bias-corrected; dw/dt is the
// backward difference of the last two samples. No heap; fixed-size 3x3 arithmetic.
#pragma once

#include <cmath>

#include "elbowcal/types.hpp"

namespace elbowcal {

struct LeverArmParams {
  bool enabled = true;
  /// Forgetting time of the normal equations [s], default 60 (the mounting is fixed; this only
  /// bounds the sums and lets a re-mounted sensor be relearnt).
  double forgetting_s = 60.0;
  /// Ridge term added to the normal matrix [(rad/s)^4 samples], default 1: keeps o at 0 until the
  /// motion has excited it.
  double ridge = 1.0;
  /// The estimate is clipped to this distance [m], default 0.5 (a wearable's sensor is within a
  /// segment's length of the joint).
  double max_lever_m = 0.5;
};

class LeverArmCompensator {
 public:
  LeverArmCompensator() = default;
  LeverArmCompensator(const LeverArmParams& params, double sample_period_s) { configure(params, sample_period_s); }

  void configure(const LeverArmParams& params, double sample_period_s) {
    params_ = params;
    sample_period_s_ = sample_period_s > 0.0 && std::isfinite(sample_period_s) ? sample_period_s : 0.01;
    decay_ = params.forgetting_s > 0.0 ? std::exp(-sample_period_s_ / params.forgetting_s) : 1.0;
    reset();
  }

  void reset() {
    normal_.setZero();
    rhs_.setZero();
    lever_m_.setZero();
    previous_rate_.setZero();
    have_previous_ = false;
  }

  /// One sample: rate [rad/s] (bias-corrected), accelerometer [m/s^2], the filter's gravity
  /// direction in the sensor frame (unit, R^T z, before this sample). Returns the compensated
  /// accelerometer sample.
  Vec3 compensate(const Vec3& rate_rad_s, const Vec3& acc_m_s2, const Vec3& up_sensor) {
    if (!params_.enabled) return acc_m_s2;
    const Mat3 wx = cross_matrix(rate_rad_s);
    Mat3 k = wx * wx;
    if (have_previous_) k += cross_matrix((rate_rad_s - previous_rate_) / sample_period_s_);
    previous_rate_ = rate_rad_s;
    have_previous_ = true;
    const Vec3 residual = acc_m_s2 - kGravity_m_s2 * up_sensor;
    normal_ = decay_ * normal_ + k.transpose() * k;
    rhs_ = decay_ * rhs_ + k.transpose() * residual;
    const Mat3 m = normal_ + params_.ridge * Mat3::Identity();
    Vec3 o = m.llt().solve(rhs_);
    if (!o.allFinite()) o = Vec3::Zero();
    const double n = o.norm();
    if (n > params_.max_lever_m) o *= params_.max_lever_m / n;
    lever_m_ = o;
    return acc_m_s2 - k * o;
  }

  /// Current lever-arm estimate, centre to sensor, sensor frame [m].
  const Vec3& lever_m() const { return lever_m_; }
  const LeverArmParams& params() const { return params_; }

 private:
  static Mat3 cross_matrix(const Vec3& v) {
    Mat3 m;
    m << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
    return m;
  }

  LeverArmParams params_{};
  double sample_period_s_ = 0.01;
  double decay_ = 1.0;
  Mat3 normal_ = Mat3::Zero();
  Vec3 rhs_ = Vec3::Zero();
  Vec3 lever_m_ = Vec3::Zero();
  Vec3 previous_rate_ = Vec3::Zero();
  bool have_previous_ = false;
};

}  // namespace elbowcal
