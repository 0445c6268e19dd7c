// Elbow angles by a generalised Euler decomposition about arbitrary axes (after Piovan & Bullo,
// IEEE T-RO 28(3), 2012; derivation and sign conventions in docs/angles.md).
//
// Model, with R(t) = R(1<-2)(t) = R1^T R2 and R0 = R(1<-2) at the zero pose:
//
//   R(t) = Rot(a, flexion) * Rot(c, carrying) * R0 * Rot(b, pronation)
//        <=>  R(t) R0^T = Rot(a, flexion) * Rot(c, carrying) * Rot(b', pronation)
//
//   a  = flexion axis, unit, IMU1 (upper-arm) frame
//   b  = pronation axis, unit, IMU2 (forearm) frame;  b' = R0 b  (b in IMU1 frame at the zero pose)
//   c  = normalise(a x b'), the carrying axis, IMU1 frame
//
// Every rotation has such a decomposition (c is orthogonal to both a and b'); of its two branches the
// one with the smaller |carrying| is returned, so R = R0 gives (0, 0, 0). Angles are in (-pi, pi].
// Cost per call: two 3x3 mat-vec products, 3 portable atan2 (~60 flops each), 3 sqrt, ~150 other
// flops; no allocation, no throw, no libm transcendental (portable_math.hpp: bit-identical across
// platforms).
#pragma once

#include "elbowcal/types.hpp"

namespace elbowcal {

/// The three angles of R(1<-2)(t) relative to the zero pose [rad], each in (-pi, pi].
struct ElbowAngles {
  double flexion_rad = 0.0;    ///< about the flexion axis a (IMU1)
  double pronation_rad = 0.0;  ///< about the pronation axis b (IMU2)
  double carrying_rad = 0.0;   ///< residual about a x b': carrying-angle change (quality signal)
};

struct ElbowAngleParams {
  /// Smallest accepted angle between a and b' [rad], default 5 deg. Below it the axes count as
  /// parallel: the split between flexion and pronation is ill-conditioned (errors grow as
  /// 1/sin(angle)) and the decomposition is refused. Also applied symmetrically near 180 deg.
  double min_axis_separation_rad = 5.0 * kRadPerDeg;
};

/// Everything that depends only on the axis pair and the zero pose; computed once per axis update
/// by ElbowAngleDecomposer::set_axes(), then reused every tick.
struct ElbowAngleCoefficients {
  Vec3 flexion_axis_upper = Vec3::UnitX();        ///< a, unit, IMU1 frame
  Vec3 pronation_axis_fore = Vec3::UnitY();       ///< b, unit, IMU2 frame
  Vec3 pronation_axis_zero_upper = Vec3::UnitY(); ///< b' = R0 b, unit, IMU1 frame
  Vec3 carrying_axis_upper = Vec3::UnitZ();       ///< c = normalise(a x b'), IMU1 frame
  Vec3 carrying_axis_zero_fore = Vec3::UnitZ();   ///< R0^T c: c carried into IMU2 at the zero pose
  Vec3 carrying_cross_pronation = -Vec3::UnitX(); ///< c x b', IMU1 frame (unit)
  double cos_axis_angle = 0.0;                    ///< a . b' [1]
  double sin_axis_angle = 1.0;                    ///< |a x b'| [1], > 0
  double axis_angle_rad = kPi / 2;                ///< angle between a and b' [rad], in (0, pi)
};

/// Precomputes the per-axis-pair coefficients; decompose() is then the per-tick call.
class ElbowAngleDecomposer {
 public:
  explicit ElbowAngleDecomposer(const ElbowAngleParams& params = {});

  /// Sets the zero pose R0 = R(1<-2) and the axes (need not be unit; they are normalised).
  /// Returns false and keeps the previous coefficients when an input is non-finite, an axis is
  /// (near) zero, or a and R0 b are within min_axis_separation_rad of parallel/antiparallel.
  bool set_axes(const Mat3& r_zero_upper_from_fore, const Vec3& flexion_axis_upper,
                const Vec3& pronation_axis_fore);

  /// True once set_axes() has succeeded.
  bool ready() const { return ready_; }

  /// Decomposes R(1<-2)(t) (a rotation matrix). Returns false and leaves `out` untouched when not
  /// ready() or when R is non-finite. Never writes NaN.
  bool decompose(const Mat3& r_upper_from_fore, ElbowAngles& out) const;
  /// Same, with R(1<-2)(t) = q1^-1 q2 as a quaternion (normalised here; either sign).
  bool decompose(const Quat& q_upper_from_fore, ElbowAngles& out) const;

  /// Inverse of decompose(): R(1<-2) = Rot(a, flex) Rot(c, carry) R0 Rot(b, pro). False when not
  /// ready() or an angle is non-finite (`out` untouched).
  bool compose(const ElbowAngles& angles, Mat3& out) const;

  const ElbowAngleCoefficients& coefficients() const { return coeffs_; }
  const ElbowAngleParams& params() const { return params_; }

 private:
  ElbowAngleParams params_;
  double min_sin_axis_angle_ = 0.0;  // sin(min_axis_separation_rad)
  ElbowAngleCoefficients coeffs_;
  Mat3 r_zero_upper_from_fore_ = Mat3::Identity();
  bool ready_ = false;
};

/// One-shot form: set_axes() then decompose(). Returns false (out untouched) when a and R0 b are
/// (near) parallel or any input is non-finite.
bool decompose_elbow(const Mat3& r_upper_from_fore, const Mat3& r_zero_upper_from_fore,
                     const Vec3& flexion_axis_upper, const Vec3& pronation_axis_fore,
                     ElbowAngles& out, const ElbowAngleParams& params = {});

/// One-shot inverse (for tests and the simulator): builds R(1<-2) from the angles.
bool compose_elbow(const ElbowAngles& angles, const Mat3& r_zero_upper_from_fore,
                   const Vec3& flexion_axis_upper, const Vec3& pronation_axis_fore, Mat3& out,
                   const ElbowAngleParams& params = {});

/// Signs the pronation axis to point proximally (wrist -> elbow), the convention of docs/angles.md:
/// out = +-b with out . acc_dir_fore_zero > 0. acc_dir_fore_zero is IMU2's mean accelerometer
/// direction at the zero pose (ZeroPose::acc_dir_fore), which points up; with the forearm below
/// horizontal the elbow is above the wrist. Returns false (out untouched) when an input is non-finite
/// or zero, or when |cos angle(b, up)| < min_abs_cos (forearm too close to horizontal to tell;
/// default 0.17, about 10 deg below horizontal).
bool sign_pronation_axis_proximal(const Vec3& pronation_axis_fore, const Vec3& acc_dir_fore_zero,
                                  Vec3& out, double min_abs_cos = 0.17);

/// Rotation matrix of a right-handed rotation by angle_rad about unit_axis (Rodrigues).
Mat3 rotation_about(const Vec3& unit_axis, double angle_rad);
/// The same from the angle's cosine and sine (no trigonometry).
Mat3 rotation_about(const Vec3& unit_axis, double cos_angle, double sin_angle);

}  // namespace elbowcal
