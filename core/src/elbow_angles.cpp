// Generalised Euler decomposition about (a, c = a x b', b'); derivation in docs/angles.md.
#include "elbowcal/elbow_angles.hpp"

#include <cmath>

#include "elbowcal/portable_math.hpp"

namespace elbowcal {

namespace {

// Axis vectors shorter than this are treated as missing (they cannot be normalised reliably).
constexpr double kMinAxisNorm = 1e-9;
// R0 must be a rotation to this tolerance (max |R0^T R0 - I| entry); a quaternion-derived matrix is
// orthonormal to ~1e-15, so this only rejects garbage.
constexpr double kOrthonormalTolerance = 1e-6;

// Scalar vector algebra with a fixed evaluation order. Eigen's vectorised products use fused
// multiply-add on aarch64 (NEON vfma, untouched by -ffp-contract=off) and reduce in a different order
// than scalar code, so they would not give the same bits as an x86 build.
inline double dot3(const Vec3& a, const Vec3& b) { return a(0) * b(0) + a(1) * b(1) + a(2) * b(2); }
inline double norm3(const Vec3& a) { return std::sqrt(dot3(a, a)); }
inline Vec3 cross3(const Vec3& a, const Vec3& b) {
  return Vec3(a(1) * b(2) - a(2) * b(1), a(2) * b(0) - a(0) * b(2), a(0) * b(1) - a(1) * b(0));
}
inline Vec3 mul(const Mat3& m, const Vec3& v) {  // m v
  return Vec3(m(0, 0) * v(0) + m(0, 1) * v(1) + m(0, 2) * v(2),
              m(1, 0) * v(0) + m(1, 1) * v(1) + m(1, 2) * v(2),
              m(2, 0) * v(0) + m(2, 1) * v(1) + m(2, 2) * v(2));
}
inline Vec3 mul_transposed(const Mat3& m, const Vec3& v) {  // m^T v
  return Vec3(m(0, 0) * v(0) + m(1, 0) * v(1) + m(2, 0) * v(2),
              m(0, 1) * v(0) + m(1, 1) * v(1) + m(2, 1) * v(2),
              m(0, 2) * v(0) + m(1, 2) * v(1) + m(2, 2) * v(2));
}
inline Mat3 mul(const Mat3& a, const Mat3& b) {  // a b
  Mat3 out;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) out(i, j) = a(i, 0) * b(0, j) + a(i, 1) * b(1, j) + a(i, 2) * b(2, j);
  }
  return out;
}
inline Vec3 scaled(const Vec3& v, double s) { return Vec3(v(0) * s, v(1) * s, v(2) * s); }
inline Vec3 sum3(const Vec3& a, const Vec3& b, const Vec3& c) {
  return Vec3(a(0) + b(0) + c(0), a(1) + b(1) + c(1), a(2) + b(2) + c(2));
}

// Rodrigues with precomputed cos/sin: Rot(axis, t) v for a unit axis.
inline Vec3 rotate_about(const Vec3& unit_axis, double cos_t, double sin_t, const Vec3& v) {
  return sum3(scaled(v, cos_t), scaled(cross3(unit_axis, v), sin_t),
              scaled(unit_axis, dot3(unit_axis, v) * (1.0 - cos_t)));
}

// atan2 mapped into (-pi, pi]: atan2 returns -pi for (-0, negative x).
inline double atan2_half_open(double y, double x) {
  const double t = portable_atan2(y, x);
  return t <= -kPi ? kPi : t;
}

}  // namespace

Mat3 rotation_about(const Vec3& unit_axis, double cos_t, double sin_t) {
  // Column j is Rot(axis, angle) e_j.
  Mat3 out;
  for (int j = 0; j < 3; ++j) out.col(j) = rotate_about(unit_axis, cos_t, sin_t, Vec3::Unit(j));
  return out;
}

Mat3 rotation_about(const Vec3& unit_axis, double angle_rad) {
  double sin_t = 0.0;
  double cos_t = 1.0;
  portable_sincos(angle_rad, sin_t, cos_t);
  return rotation_about(unit_axis, cos_t, sin_t);
}

ElbowAngleDecomposer::ElbowAngleDecomposer(const ElbowAngleParams& params) : params_(params) {
  if (!std::isfinite(params_.min_axis_separation_rad) || params_.min_axis_separation_rad < 0.0 ||
      params_.min_axis_separation_rad >= kPi / 2) {
    params_.min_axis_separation_rad = ElbowAngleParams{}.min_axis_separation_rad;
  }
  double cos_unused = 0.0;
  portable_sincos(params_.min_axis_separation_rad, min_sin_axis_angle_, cos_unused);
}

bool ElbowAngleDecomposer::set_axes(const Mat3& r_zero_upper_from_fore,
                                    const Vec3& flexion_axis_upper,
                                    const Vec3& pronation_axis_fore) {
  if (!r_zero_upper_from_fore.allFinite() || !flexion_axis_upper.allFinite() ||
      !pronation_axis_fore.allFinite()) {
    return false;
  }
  const double flex_norm = norm3(flexion_axis_upper);
  const double pro_norm = norm3(pronation_axis_fore);
  if (!(flex_norm > kMinAxisNorm) || !(pro_norm > kMinAxisNorm) || !std::isfinite(flex_norm) ||
      !std::isfinite(pro_norm)) {
    return false;
  }
  const Mat3 gram = mul(Mat3(r_zero_upper_from_fore.transpose()), r_zero_upper_from_fore) - Mat3::Identity();
  if (!(gram.cwiseAbs().maxCoeff() <= kOrthonormalTolerance) ||
      !(r_zero_upper_from_fore.determinant() > 0.0)) {
    return false;
  }

  ElbowAngleCoefficients k;
  k.flexion_axis_upper = scaled(flexion_axis_upper, 1.0 / flex_norm);
  k.pronation_axis_fore = scaled(pronation_axis_fore, 1.0 / pro_norm);
  const Vec3 b_zero = mul(r_zero_upper_from_fore, k.pronation_axis_fore);
  k.pronation_axis_zero_upper = scaled(b_zero, 1.0 / norm3(b_zero));
  const Vec3 cross = cross3(k.flexion_axis_upper, k.pronation_axis_zero_upper);
  k.sin_axis_angle = norm3(cross);
  k.cos_axis_angle = dot3(k.flexion_axis_upper, k.pronation_axis_zero_upper);
  // Both parallel and antiparallel pairs leave the flexion/pronation split undetermined.
  if (!(k.sin_axis_angle >= min_sin_axis_angle_) ||
      !(k.sin_axis_angle > 0.0)) {
    return false;
  }
  k.axis_angle_rad = portable_atan2(k.sin_axis_angle, k.cos_axis_angle);
  k.carrying_axis_upper = scaled(cross, 1.0 / k.sin_axis_angle);
  k.carrying_axis_zero_fore = mul_transposed(r_zero_upper_from_fore, k.carrying_axis_upper);
  k.carrying_cross_pronation = cross3(k.carrying_axis_upper, k.pronation_axis_zero_upper);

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
  const Vec3 w = mul(r_upper_from_fore, k.pronation_axis_fore);
  const double gamma_sin = norm3(cross3(a, w));
  const double gamma_cos = dot3(a, w);
  const double gamma_norm = std::sqrt(gamma_sin * gamma_sin + gamma_cos * gamma_cos);
  if (!(gamma_norm > 0.0) || !std::isfinite(gamma_norm)) return false;
  const double gamma = portable_atan2(gamma_sin, gamma_cos);
  const double carrying = gamma - k.axis_angle_rad;  // in (-pi, pi)
  const double cos_g = gamma_cos / gamma_norm;
  const double sin_g = gamma_sin / gamma_norm;
  const double cos_carry = cos_g * k.cos_axis_angle + sin_g * k.sin_axis_angle;
  const double sin_carry = sin_g * k.cos_axis_angle - cos_g * k.sin_axis_angle;

  // Flexion: the rotation about a taking v = Rot(c, carry) b' to w (both have the same a-component).
  const Vec3 v = scaled(b_zero, cos_carry) + scaled(k.carrying_cross_pronation, sin_carry);
  const double flex_x = dot3(v, w) - dot3(a, v) * dot3(a, w);
  const double flex_y = dot3(a, cross3(v, w));
  const double flex_norm = std::sqrt(flex_x * flex_x + flex_y * flex_y);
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
  const Vec3 q_c = mul(r_upper_from_fore, k.carrying_axis_zero_fore);
  const Vec3 u = rotate_about(a, cos_flex, -sin_flex, q_c);
  const Vec3 y = rotate_about(c, cos_carry, -sin_carry, u);
  const double pronation = atan2_half_open(dot3(b_zero, cross3(c, y)), dot3(c, y));

  if (!std::isfinite(flexion) || !std::isfinite(pronation) || !std::isfinite(carrying)) return false;
  out.flexion_rad = flexion;
  out.pronation_rad = pronation;
  out.carrying_rad = carrying <= -kPi ? kPi : carrying;
  return true;
}

bool ElbowAngleDecomposer::decompose(const Quat& q_upper_from_fore, ElbowAngles& out) const {
  const Quat& q = q_upper_from_fore;
  const double norm = std::sqrt(q.w() * q.w() + q.x() * q.x() + q.y() * q.y() + q.z() * q.z());
  if (!std::isfinite(norm) || !(norm > 0.0)) return false;
  const double inv = 1.0 / norm;
  // Quaternion::toRotationMatrix is scalar code in Eigen (same bits everywhere).
  return decompose(Quat(q.w() * inv, q.x() * inv, q.y() * inv, q.z() * inv).toRotationMatrix(), out);
}

bool ElbowAngleDecomposer::compose(const ElbowAngles& angles, Mat3& out) const {
  if (!ready_ || !std::isfinite(angles.flexion_rad) || !std::isfinite(angles.pronation_rad) ||
      !std::isfinite(angles.carrying_rad)) {
    return false;
  }
  out = mul(mul(mul(rotation_about(coeffs_.flexion_axis_upper, angles.flexion_rad),
                    rotation_about(coeffs_.carrying_axis_upper, angles.carrying_rad)),
                r_zero_upper_from_fore_),
            rotation_about(coeffs_.pronation_axis_fore, angles.pronation_rad));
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
  const double norms = norm3(pronation_axis_fore) * norm3(acc_dir_fore_zero);
  if (!(norms > 0.0) || !std::isfinite(norms)) return false;
  const double cos_up = dot3(pronation_axis_fore, acc_dir_fore_zero) / norms;
  if (!(std::fabs(cos_up) >= min_abs_cos)) return false;
  out = cos_up > 0.0 ? pronation_axis_fore : Vec3(-pronation_axis_fore);
  return true;
}

}  // namespace elbowcal
