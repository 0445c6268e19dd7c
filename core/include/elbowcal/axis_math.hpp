// Geometry and small linear algebra of the joint-axis estimator: moves on the unit sphere and circle,
// the multi-start pairs, and a fixed-loop 5x5 Cholesky factorisation with the inverse diagonal.
// Nothing allocated; no trigonometry where a decision depends on the result (same bits on every host).
#pragma once

#include <Eigen/Core>
#include <cmath>

#include "elbowcal/types.hpp"

namespace elbowcal {

using Vec5 = Eigen::Matrix<double, 5, 1>;
using Mat5 = Eigen::Matrix<double, 5, 5>;

namespace axis_detail {

/// Tangent basis of the unit sphere at one axis, columns (t1, t2).
using Tangent = Eigen::Matrix<double, 3, 2>;

/// Orthonormal tangent basis (t1, t2) of the unit sphere at unit v: t1 = v x e_i / |.| with e_i the
/// coordinate axis least aligned with v (|v_i| smallest), t2 = v x t1. Defined everywhere.
Tangent tangent_basis(const Vec3& v);
/// Move on the sphere: normalise(v + T u). No chart, no pole.
Vec3 retract(const Vec3& v, const Tangent& tangent, const Eigen::Vector2d& u);
/// Starting pair number i (0..8): combinations of e_x, e_y, e_z, most distinct first.
void start_pair(int i, Vec3& flexion, Vec3& pronation);
/// Move on the unit circle: normalise(h + du * (-h_y, h_x)) (the heading as (cos, sin), no trig).
Eigen::Vector2d rotate_heading(const Eigen::Vector2d& h, double du);
/// Angle between unit vectors regardless of sign [rad] (the cost cannot tell a from -a).
double axis_angle_rad(const Vec3& u, const Vec3& v);
/// |u x v| for unit vectors: the sine of the angle, ~ the angle [rad] for small moves (no trig, so
/// decisions based on it are bit-identical across hosts).
inline double axis_sine(const Vec3& u, const Vec3& v) { return u.cross(v).norm(); }

/// v / |v|, or fallback when v is zero or not finite.
inline Vec3 safe_unit(const Vec3& v, const Vec3& fallback) {
  const double n = v.norm();
  if (!(n > 1e-9) || !std::isfinite(n)) return fallback;
  return v / n;
}

/// Rotation about earth z by the heading given as (cos, sin).
inline Mat3 rz(const Eigen::Vector2d& cs) {
  Mat3 m = Mat3::Identity();
  const double c = cs[0];
  const double sn = cs[1];
  m(0, 0) = c;
  m(0, 1) = -sn;
  m(1, 0) = sn;
  m(1, 1) = c;
  return m;
}

/// H = L L^T for a symmetric 5x5 (lower triangle read), fixed loops: Eigen's LLT takes its dynamic,
/// blocked triangular-solve path for the inverse (about 5 k instructions per call, twice a tick).
/// False unless positive definite.
inline bool cholesky5(const Mat5& h, double (&l)[5][5]) {
  for (int j = 0; j < 5; ++j) {
    double d = h(j, j);
    for (int k = 0; k < j; ++k) d -= l[j][k] * l[j][k];
    if (!(d > 0.0) || !std::isfinite(d)) return false;
    l[j][j] = std::sqrt(d);
    for (int i = j + 1; i < 5; ++i) {
      double s = h(i, j);
      for (int k = 0; k < j; ++k) s -= l[i][k] * l[j][k];
      l[i][j] = s / l[j][j];
    }
  }
  return true;
}

/// The diagonal of (J^T J)^-1 (all that the information rates and std-devs use), with the heading
/// row made trivial when it is not estimated: (H^-1)_ii = sum_r (L^-1)_ri^2. False when gn is not
/// positive definite or the result not finite.
inline bool inverse_diagonal(const Mat5& gn, bool heading_estimated, Vec5& inv_diagonal) {
  Mat5 m = gn;
  if (!heading_estimated) {
    m.row(4).setZero();
    m.col(4).setZero();
    m(4, 4) = 1.0;
  }
  double l[5][5] = {};
  if (!cholesky5(m, l)) return false;
  double l_inv[5][5] = {};
  for (int i = 0; i < 5; ++i) {
    l_inv[i][i] = 1.0 / l[i][i];
    for (int r = i + 1; r < 5; ++r) {
      double s = 0.0;
      for (int k = i; k < r; ++k) s -= l[r][k] * l_inv[k][i];
      l_inv[r][i] = s / l[r][r];
    }
  }
  for (int i = 0; i < 5; ++i) {
    double s = 0.0;
    for (int r = i; r < 5; ++r) s += l_inv[r][i] * l_inv[r][i];
    inv_diagonal[i] = s;
  }
  return inv_diagonal.allFinite();
}

}  // namespace axis_detail
}  // namespace elbowcal
