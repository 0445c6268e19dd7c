// Self-contained synthetic 2-DoF elbow data for the joint-axis estimator's tests and benchmarks
// (independent of sim/, so the estimator is checked against its own ground truth).
//
// Geometry: R(1<-2)(t) = Rot(a, flexion(t)) * R0 * Rot(b, pronation(t)), with a the flexion axis in
// IMU1 coordinates, b the pronation axis in IMU2 coordinates (both random), and R0 a random
// mounting with angle(a, R0 b) in [70, 110] deg like a real elbow. The upper arm's sensor turns
// slowly in every degree of freedom. Gyros are body rates plus white noise; the orientations get a
// Gauss-Markov error (a filter's slowly varying error) plus white noise.
//
// Portable (docs/cross.md): the random numbers, sin/cos/exp and the axis-angle conversions come from
// test_portable_inputs.hpp, not libm or std::normal_distribution, so a seed gives the same samples on
// x86-64, aarch64 and armhf.
#pragma once

#include <cmath>
#include <cstdint>
#include <random>

#include "elbowcal/types.hpp"
#include "test_portable_inputs.hpp"

namespace elbowcal::axis_synth {

struct Config {
  uint64_t seed = 1;
  double rate_hz = 100.0;           ///< sample rate [Hz]
  double rest_s = 1.0;              ///< still at the start [s]
  double speed = 1.0;               ///< scales every motion frequency (1: joint motion near 1 Hz)
  double flexion_amplitude_deg = 35.0;
  double pronation_amplitude_deg = 30.0;
  bool flexion_moves = true;
  bool pronation_moves = true;
  bool arm_moves = true;            ///< the whole arm turns slowly
  double gyro_noise_deg_s = 0.1;    ///< white gyro noise, each axis [deg/s]
  double orientation_error_deg = 0.1;   ///< Gauss-Markov orientation error std, each axis [deg]
  double orientation_error_tau_s = 1.0; ///< its correlation time [s]
  double orientation_white_deg = 0.3;   ///< white orientation noise std, each axis [deg]
  double axes_angle_deg = -1.0;     ///< angle(a, R0 b) [deg]; < 0: random in [70, 110]
  double heading_offset_rad = 0.0;  ///< heading error added to IMU2's orientation (about earth z) [rad]
  double heading_step_time_s = 1e9; ///< at this time the heading error jumps ... [s]
  double heading_step_rad = 0.0;    ///< ... to this value [rad]
  double heading_drift_rad_s = 0.0; ///< plus a linear drift of the heading error [rad/s]
  bool flexion_axis_vertical = false;  ///< upper arm held so the flexion axis is vertical, no arm motion
};

struct Sample {
  double t_s = 0.0;
  Vec3 gyr_upper_rad_s = Vec3::Zero();
  Vec3 gyr_fore_rad_s = Vec3::Zero();
  Quat q_upper = Quat::Identity();
  Quat q_fore = Quat::Identity();
  bool moving = false;
};

inline Quat rot(const Vec3& axis, double angle_rad) { return test::angle_axis(angle_rad, axis.normalized()); }

class Arm {
 public:
  explicit Arm(const Config& c) : cfg_(c), rng_(c.seed) {
    test::Normal g(0.0, 1.0);
    test::Uniform u(0.0, 1.0);
    const auto unit = [&] {
      Vec3 v = elbowcal::test::draw3(g, rng_);
      return Vec3(v.normalized());
    };
    const auto random_rotation = [&] { return Quat(elbowcal::test::draw4(g, rng_).normalized()); };
    flexion_axis_ = unit();
    pronation_axis_ = unit();
    const double gamma = (c.axes_angle_deg >= 0.0 ? c.axes_angle_deg : 70.0 + 40.0 * u(rng_)) * kRadPerDeg;
    Vec3 perp = flexion_axis_.cross(unit()).normalized();
    const Vec3 target = test::portable_cos(gamma) * flexion_axis_ + test::portable_sin(gamma) * perp;
    r0_ = Quat::FromTwoVectors(pronation_axis_, target) * rot(pronation_axis_, 2.0 * kPi * u(rng_));
    mount_upper_ = random_rotation();
    for (int i = 0; i < 3; ++i) {
      arm_amp_[i] = (20.0 + 30.0 * u(rng_)) * kRadPerDeg;
      arm_freq_[i] = 0.05 + 0.12 * u(rng_);
      arm_phase_[i] = 2.0 * kPi * u(rng_);
    }
    f_flex_ = 0.8 + 0.4 * u(rng_);
    f_pro_ = 0.7 + 0.4 * u(rng_);
    ph_flex_ = 2.0 * kPi * u(rng_);
    ph_pro_ = 2.0 * kPi * u(rng_);
  }

  const Vec3& flexion_axis() const { return flexion_axis_; }
  const Vec3& pronation_axis() const { return pronation_axis_; }
  const Config& config() const { return cfg_; }
  /// Heading error of IMU2's orientation at t [rad]; the estimator's delta should become -this.
  double heading_error_rad(double t) const {
    return (t >= cfg_.heading_step_time_s ? cfg_.heading_step_rad : cfg_.heading_offset_rad) + cfg_.heading_drift_rad_s * t;
  }

  /// True orientations at time t (sensor-to-earth).
  void truth(double t, Quat& q_upper, Quat& q_fore) const {
    const double tau = std::max(t - cfg_.rest_s, 0.0) * cfg_.speed;
    Quat arm = Quat::Identity();
    if (cfg_.flexion_axis_vertical) {
      arm = Quat::FromTwoVectors(mount_upper_ * flexion_axis_, Vec3::UnitZ());
    } else if (cfg_.arm_moves) {
      double ang[3];
      for (int i = 0; i < 3; ++i) {
        ang[i] = arm_amp_[i] * (test::portable_sin(2.0 * kPi * arm_freq_[i] * tau + arm_phase_[i]) - test::portable_sin(arm_phase_[i]));
      }
      arm = rot(Vec3::UnitZ(), ang[0]) * rot(Vec3::UnitY(), ang[1]) * rot(Vec3::UnitX(), ang[2]);
    }
    const double w1 = 2.0 * kPi * f_flex_ * tau;
    const double w2 = 2.0 * kPi * f_pro_ * tau;
    const double flex = cfg_.flexion_moves
                            ? cfg_.flexion_amplitude_deg * kRadPerDeg * (0.75 * test::portable_sin(w1 + ph_flex_) + 0.25 * test::portable_sin(1.7 * w1) - 0.75 * test::portable_sin(ph_flex_))
                            : 0.0;
    const double pro = cfg_.pronation_moves
                           ? cfg_.pronation_amplitude_deg * kRadPerDeg * (0.75 * test::portable_sin(w2 + ph_pro_) + 0.25 * test::portable_sin(1.3 * w2) - 0.75 * test::portable_sin(ph_pro_))
                           : 0.0;
    q_upper = arm * mount_upper_;
    const Quat rel = rot(flexion_axis_, flex) * r0_ * rot(pronation_axis_, pro);
    q_fore = q_upper * rel;
  }

  /// Next measured sample (sequential: the noise processes have state).
  Sample next() {
    Sample s;
    s.t_s = static_cast<double>(k_) / cfg_.rate_hz;
    ++k_;
    Quat qu;
    Quat qf;
    truth(s.t_s, qu, qf);
    s.gyr_upper_rad_s = body_rate(s.t_s, true) + gyro_noise();
    s.gyr_fore_rad_s = body_rate(s.t_s, false) + gyro_noise();
    const double a = test::exp(-1.0 / (cfg_.rate_hz * cfg_.orientation_error_tau_s));
    const double drive = cfg_.orientation_error_deg * kRadPerDeg * std::sqrt(1.0 - a * a);
    test::Normal g(0.0, 1.0);
    for (int i = 0; i < 3; ++i) {
      err_upper_[i] = a * err_upper_[i] + drive * g(rng_);
      err_fore_[i] = a * err_fore_[i] + drive * g(rng_);
    }
    const double white = cfg_.orientation_white_deg * kRadPerDeg;
    const Vec3 eu = err_upper_ + white * elbowcal::test::draw3(g, rng_);
    const Vec3 ef = err_fore_ + white * elbowcal::test::draw3(g, rng_);
    s.q_upper = qu * small(eu);
    s.q_fore = rot(Vec3::UnitZ(), heading_error_rad(s.t_s)) * qf * small(ef);
    s.moving = s.t_s >= cfg_.rest_s;
    return s;
  }

  /// Rotation by the rotation vector v [rad].
  static Quat small(const Vec3& v) { return test::rotation_vector(v); }

 private:
  Vec3 body_rate(double t, bool upper) const {
    const double h = 1e-5;
    Quat a_u, a_f, b_u, b_f;
    truth(t - h, a_u, a_f);
    truth(t + h, b_u, b_f);
    const Quat d = upper ? (a_u.conjugate() * b_u) : (a_f.conjugate() * b_f);
    double angle = 0.0;
    Vec3 axis = Vec3::UnitX();
    test::to_angle_axis(d.normalized(), angle, axis);
    return axis * (angle / (2.0 * h));
  }

  Vec3 gyro_noise() {
    test::Normal g(0.0, cfg_.gyro_noise_deg_s * kRadPerDeg);
    return elbowcal::test::draw3(g, rng_);
  }

  Config cfg_;
  std::mt19937_64 rng_;
  Vec3 flexion_axis_;
  Vec3 pronation_axis_;
  Quat r0_;
  Quat mount_upper_;
  double arm_amp_[3]{};
  double arm_freq_[3]{};
  double arm_phase_[3]{};
  double f_flex_ = 1.0;
  double f_pro_ = 1.0;
  double ph_flex_ = 0.0;
  double ph_pro_ = 0.0;
  long k_ = 0;
  Vec3 err_upper_ = Vec3::Zero();
  Vec3 err_fore_ = Vec3::Zero();
};

/// Sign-agnostic angle between axes [deg].
inline double axis_error_deg(const Vec3& estimate, const Vec3& truth) {
  return portable_atan2(estimate.cross(truth).norm(), std::abs(estimate.dot(truth))) * kDegPerRad;
}

}  // namespace elbowcal::axis_synth
