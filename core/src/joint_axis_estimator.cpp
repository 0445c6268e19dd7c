// Non-template parts of the joint-axis estimator: the heading mode's name (axis_estimator_params.hpp),
// the sphere and circle geometry (axis_math.hpp) and the minor rate (axis_window.hpp).
#include "elbowcal/axis_estimator_params.hpp"
#include "elbowcal/axis_math.hpp"
#include "elbowcal/axis_window.hpp"

#include <algorithm>
#include <cmath>

namespace elbowcal {

const char* to_string(AxisHeadingMode m) {
  switch (m) {
    case AxisHeadingMode::fixed: return "fixed";
    case AxisHeadingMode::estimated: return "estimated";
  }
  return "?";
}

namespace axis_detail {

Eigen::Vector2d rotate_heading(const Eigen::Vector2d& h, double du) {
  const Eigen::Vector2d moved(h[0] - du * h[1], h[1] + du * h[0]);
  const double n = moved.norm();
  if (!(n > 1e-12) || !std::isfinite(n)) return h;
  return moved / n;
}

Eigen::Matrix<double, 3, 2> tangent_basis(const Vec3& v) {
  // The coordinate axis least aligned with v is at least 54.7 deg away from it, so v x e_i never
  // vanishes: no pole, no chart switch.
  const Vec3 mag = v.cwiseAbs();
  int i = 0;
  if (mag[1] < mag[i]) i = 1;
  if (mag[2] < mag[i]) i = 2;
  const Vec3 t1 = v.cross(Vec3::Unit(i)).normalized();
  const Vec3 t2 = v.cross(t1);
  Eigen::Matrix<double, 3, 2> t;
  t.col(0) = t1;
  t.col(1) = t2;
  return t;
}

Vec3 retract(const Vec3& v, const Eigen::Matrix<double, 3, 2>& tangent, const Eigen::Vector2d& u) {
  const Vec3 moved = v + tangent * u;
  const double n = moved.norm();
  if (!(n > 1e-12) || !std::isfinite(n)) return v;
  return moved / n;
}

void start_pair(int i, Vec3& flexion, Vec3& pronation) {
  // (flexion, pronation) axis indices; distinct pairs first, then the same axis in both sensors.
  static constexpr int kPairs[9][2] = {{0, 1}, {1, 2}, {2, 0}, {0, 2}, {1, 0}, {2, 1}, {0, 0}, {1, 1}, {2, 2}};
  const int k = ((i % 9) + 9) % 9;
  flexion = Vec3::Unit(kPairs[k][0]);
  pronation = Vec3::Unit(kPairs[k][1]);
}

double axis_angle_rad(const Vec3& u, const Vec3& v) {
  // atan2 of |u x v| and |u . v| is accurate near 0 and ignores the sign ambiguity.
  return std::atan2(u.cross(v).norm(), std::abs(u.dot(v)));
}

double minor_rate_rad_s(const Eigen::Matrix3d& s) {
  const double tr = s.trace();
  if (!(tr > 0.0)) return 0.0;
  const double c2 = 0.5 * (tr * tr - s.squaredNorm());
  return std::sqrt(std::max(c2, 0.0) / tr);
}

}  // namespace axis_detail
}  // namespace elbowcal
