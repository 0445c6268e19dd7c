// Shared value types of the core. Frames: each IMU's sensor frame; "earth" is ENU (x east, y north,
// z up). Quaternions are Hamilton, (w, x, y, z), and map sensor coordinates to earth coordinates.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace elbowcal {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Quat = Eigen::Quaterniond;

constexpr double kPi = 3.14159265358979323846;
constexpr double kDegPerRad = 180.0 / kPi;
constexpr double kRadPerDeg = kPi / 180.0;
constexpr double kGravity_m_s2 = 9.81;

/// An angle wrapped into [-pi, pi] [rad]. Non-finite input is returned as it is (no endless loop);
/// a loop, not fmod, so that an angle already in range keeps its bits.
inline double wrap_pi(double x_rad) {
  if (!(x_rad > -1e6 && x_rad < 1e6)) return x_rad;
  while (x_rad > kPi) x_rad -= 2.0 * kPi;
  while (x_rad < -kPi) x_rad += 2.0 * kPi;
  return x_rad;
}

/// One IMU's sample in SI units, in its own sensor frame.
struct ImuSample {
  Vec3 gyr_rad_s = Vec3::Zero();   ///< angular rate [rad/s]
  Vec3 acc_m_s2 = Vec3::Zero();    ///< specific force [m/s^2]; +g up at rest
  Vec3 mag = Vec3::Zero();         ///< magnetic field, any unit (only its direction is used)
  bool has_mag = false;            ///< false: 6D, mag ignored
};

/// Both IMUs at one tick. IMU1 is on the upper arm, IMU2 on the forearm.
struct PairedSample {
  double t_s = 0.0;   ///< time [s], strictly increasing
  ImuSample upper;    ///< IMU1, upper arm
  ImuSample fore;     ///< IMU2, forearm
};

/// True when every component is finite.
inline bool is_finite(const ImuSample& s) {
  return s.gyr_rad_s.allFinite() && s.acc_m_s2.allFinite() && (!s.has_mag || s.mag.allFinite());
}

}  // namespace elbowcal
