// Generalised Euler decomposition about (a, c = a x b', b'); derivation in docs/angles.md.
#include "elbowcal/elbow_angles.hpp"

#include <cmath>

namespace elbowcal {

namespace {

// Axis vectors shorter than this are treated as missing (they cannot be normalised reliably).
constexpr double kMinAxisNorm = 1e-9;
// R0 must be a rotation to this tolerance (max |R0^T R0 - I| entry); a quaternion-derived matrix is
// orthonormal to ~1e-15, so this only rejects garbage.
constexpr double kOrthonormalTolerance = 1e-6;

// Rodrigues with precomputed cos/sin: Rot(axis, t) v for a unit axis.
inline Vec3 rotate_about(const Vec3& unit_axis, double cos_t, double sin_t, const Vec3& v) {
  return v * cos_t + unit_axis.cross(v) * sin_t + unit_axis * (unit_axis.dot(v) * (1.0 - cos_t));
}

// atan2 mapped into (-pi, pi]: atan2 returns -pi for (-0, negative x).
inline double atan2_half_open(double y, double x) {
  const double t = std::atan2(y, x);
  return t <= -kPi ? kPi : t;
}

}  // namespace

double wrap_to_pi(double angle_rad) {
  double r = std::remainder(angle_rad, 2.0 * kPi);  // in [-pi, pi]
  if (r <= -kPi) r += 2.0 * kPi;
  if (r > kPi) r = kPi;
  return r;
}

Mat3 rotation_about(const Vec3& unit_axis, double angle_rad) {
  const double cos_t = std::cos(angle_rad);
  const double sin_t = std::sin(angle_rad);
  Mat3 skew;
  skew << 0.0, -unit_axis.z(), unit_axis.y(), unit_axis.z(), 0.0, -unit_axis.x(), -unit_axis.y(),
      unit_axis.x(), 0.0;
  return Mat3::Identity() * cos_t + skew * sin_t + (unit_axis * unit_axis.transpose()) * (1.0 - cos_t);
}

ElbowAngleDecomposer::ElbowAngleDecomposer(const ElbowAngleParams& params) : params_(params) {
  if (!std::isfinite(params_.min_axis_separation_rad) || params_.min_axis_separation_rad < 0.0 ||
      params_.min_axis_separation_rad >= kPi / 2) {
    params_.min_axis_separation_rad = ElbowAngleParams{}.min_axis_separation_rad;
  }
  min_sin_axis_angle_ = std::sin(params_.min_axis_separation_rad);
}

bool ElbowAngleDecomposer::set_axes(const Mat3& r_zero_upper_from_fore,
                                    const Vec3& flexion_axis_upper,
                                    const Vec3& pronation_axis_fore) {
  if (!r_zero_upper_from_fore.allFinite() || !flexion_axis_upper.allFinite() ||
      !pronation_axis_fore.allFinite()) {
    return false;
  }
  const double flex_norm = flexion_axis_upper.norm();
  const double pro_norm = pronation_axis_fore.norm();
  if (!(flex_norm > kMinAxisNorm) || !(pro_norm > kMinAxisNorm) || !std::isfinite(flex_norm) ||
      !std::isfinite(pro_norm)) {
    return false;
  }
  const Mat3 gram = r_zero_upper_from_fore.transpose() * r_zero_upper_from_fore - Mat3::Identity();
  if (!(gram.cwiseAbs().maxCoeff() <= kOrthonormalTolerance) ||
      !(r_zero_upper_from_fore.determinant() > 0.0)) {
    return false;
  }

  ElbowAngleCoefficients k;
  k.flexion_axis_upper = flexion_axis_upper / flex_norm;
  k.pronation_axis_fore = pronation_axis_fore / pro_norm;
  k.pronation_axis_zero_upper = (r_zero_upper_from_fore * k.pronation_axis_fore).normalized();
  const Vec3 cross = k.flexion_axis_upper.cross(k.pronation_axis_zero_upper);
  k.sin_axis_angle = cross.norm();
  k.cos_axis_angle = k.flexion_axis_upper.dot(k.pronation_axis_zero_upper);
  // Both parallel and antiparallel pairs leave the flexion/pronation split undetermined.
  if (!(k.sin_axis_angle >= min_sin_axis_angle_) ||
      !(k.sin_axis_angle > 0.0)) {
    return false;
  }
  k.axis_angle_rad = std::atan2(k.sin_axis_angle, k.cos_axis_angle);
  k.carrying_axis_upper = cross / k.sin_axis_angle;
  k.carrying_axis_zero_fore = r_zero_upper_from_fore.transpose() * k.carrying_axis_upper;
  k.carrying_cross_pronation = k.carrying_axis_upper.cross(k.pronation_axis_zero_upper);

  coeffs_ = k;
  r_zero_upper_from_fore_ = r_zero_upper_from_fore;
  ready_ = true;
  return true;
}

bool ElbowAngleDecomposer::decompose(const Mat3& r_upper_from_fore, ElbowAngles& out) const {
  if (!ready_ || !r_upper_from_fore.allFinite()) return false;
  const ElbowAngleCoefficients& k = coeffs_;
  const Vec3& a = k.flexion_axis_upper;
  const Vec3& b_zero = k.pronation_axis_zero_upper;
  const Vec3& c = k.carrying_axis_upper;

  // Q = R R0^T; Q b' = R b. Since Rot(b') fixes b' and Rot(a) fixes a:
  //   a . (Q b') = a . Rot(c, carry) b' = cos(carry + axis_angle).
  // gamma = angle(a, Q b') in [0, pi]; the branch carry = gamma - axis_angle has the smaller |carry|.
  const Vec3 w = r_upper_from_fore * k.pronation_axis_fore;
  const double gamma_sin = a.cross(w).norm();
  const double gamma_cos = a.dot(w);
  const double gamma_norm = std::hypot(gamma_sin, gamma_cos);
  if (!(gamma_norm > 0.0) || !std::isfinite(gamma_norm)) return false;
  const double gamma = std::atan2(gamma_sin, gamma_cos);
  const double carrying = gamma - k.axis_angle_rad;  // in (-pi, pi)
  const double cos_g = gamma_cos / gamma_norm;
  const double sin_g = gamma_sin / gamma_norm;
  const double cos_carry = cos_g * k.cos_axis_angle + sin_g * k.sin_axis_angle;
  const double sin_carry = sin_g * k.cos_axis_angle - cos_g * k.sin_axis_angle;

  // Flexion: the rotation about a taking v = Rot(c, carry) b' to w (both have the same a-component).
  const Vec3 v = b_zero * cos_carry + k.carrying_cross_pronation * sin_carry;
  const double flex_x = v.dot(w) - a.dot(v) * a.dot(w);
  const double flex_y = a.dot(v.cross(w));
  const double flex_norm = std::hypot(flex_x, flex_y);
  double flexion = 0.0;
  double cos_flex = 1.0;
  double sin_flex = 0.0;
  // flex_norm = 0 only at gimbal lock (Q b' = +-a); flexion is then arbitrary and the pronation
  // below absorbs the remainder, so the product is still exact.
  if (flex_norm > 0.0 && std::isfinite(flex_norm)) {
    flexion = atan2_half_open(flex_y, flex_x);
    cos_flex = flex_x / flex_norm;
    sin_flex = flex_y / flex_norm;
  }

  // Pronation from the residual Rot(b', pro) = Rot(c, -carry) Rot(a, -flex) Q, applied to c (which
  // is orthogonal to b'): y = Rot(b', pro) c = c cos(pro) + (b' x c) sin(pro).
  const Vec3 q_c = r_upper_from_fore * k.carrying_axis_zero_fore;
  const Vec3 u = rotate_about(a, cos_flex, -sin_flex, q_c);
  const Vec3 y = rotate_about(c, cos_carry, -sin_carry, u);
  const double pronation = atan2_half_open(b_zero.dot(c.cross(y)), c.dot(y));

  if (!std::isfinite(flexion) || !std::isfinite(pronation) || !std::isfinite(carrying)) return false;
  out.flexion_rad = flexion;
  out.pronation_rad = pronation;
  out.carrying_rad = carrying <= -kPi ? kPi : carrying;
  return true;
}

bool ElbowAngleDecomposer::decompose(const Quat& q_upper_from_fore, ElbowAngles& out) const {
  const double norm = q_upper_from_fore.norm();
  if (!std::isfinite(norm) || !(norm > 0.0)) return false;
  return decompose(Quat(q_upper_from_fore.coeffs() / norm).toRotationMatrix(), out);
}

bool ElbowAngleDecomposer::compose(const ElbowAngles& angles, Mat3& out) const {
  if (!ready_ || !std::isfinite(angles.flexion_rad) || !std::isfinite(angles.pronation_rad) ||
      !std::isfinite(angles.carrying_rad)) {
    return false;
  }
  out = rotation_about(coeffs_.flexion_axis_upper, angles.flexion_rad) *
        rotation_about(coeffs_.carrying_axis_upper, angles.carrying_rad) * r_zero_upper_from_fore_ *
        rotation_about(coeffs_.pronation_axis_fore, angles.pronation_rad);
  return true;
}

bool decompose_elbow(const Mat3& r_upper_from_fore, const Mat3& r_zero_upper_from_fore,
                     const Vec3& flexion_axis_upper, const Vec3& pronation_axis_fore,
                     ElbowAngles& out, const ElbowAngleParams& params) {
  ElbowAngleDecomposer decomposer(params);
  if (!decomposer.set_axes(r_zero_upper_from_fore, flexion_axis_upper, pronation_axis_fore)) {
    return false;
  }
  return decomposer.decompose(r_upper_from_fore, out);
}

bool compose_elbow(const ElbowAngles& angles, const Mat3& r_zero_upper_from_fore,
                   const Vec3& flexion_axis_upper, const Vec3& pronation_axis_fore, Mat3& out,
                   const ElbowAngleParams& params) {
  ElbowAngleDecomposer decomposer(params);
  if (!decomposer.set_axes(r_zero_upper_from_fore, flexion_axis_upper, pronation_axis_fore)) {
    return false;
  }
  return decomposer.compose(angles, out);
}

bool sign_pronation_axis_proximal(const Vec3& pronation_axis_fore, const Vec3& acc_dir_fore_zero,
                                  Vec3& out, double min_abs_cos) {
  if (!pronation_axis_fore.allFinite() || !acc_dir_fore_zero.allFinite() ||
      !std::isfinite(min_abs_cos)) {
    return false;
  }
  const double norms = pronation_axis_fore.norm() * acc_dir_fore_zero.norm();
  if (!(norms > 0.0) || !std::isfinite(norms)) return false;
  const double cos_up = pronation_axis_fore.dot(acc_dir_fore_zero) / norms;
  if (!(std::fabs(cos_up) >= min_abs_cos)) return false;
  out = cos_up > 0.0 ? pronation_axis_fore : Vec3(-pronation_axis_fore);
  return true;
}

}  // namespace elbowcal
