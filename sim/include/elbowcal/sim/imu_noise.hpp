// Sensor error model of one simulated IMU: white noise per sample, a random constant gyro bias per axis
// that may also random-walk, an optional constant accelerometer bias, and magnetometer noise. Used by
// ArmSimulator for the recording and reusable by the firmware's chip models (which sample the noise-free
// PhysicalState at their own times).
#pragma once

#include <cstdint>

#include "elbowcal/sim/random.hpp"
#include "elbowcal/types.hpp"

namespace elbowcal::sim {

/// Error-model parameters of one IMU. Defaults are MTw-class (the project's accuracy targets).
struct ImuNoiseParams {
  double gyro_noise_rad_s = 0.1 * kRadPerDeg;       ///< white gyro noise, std per sample [rad/s]; 0.1 deg/s
  double gyro_bias_max_rad_s = 0.5 * kRadPerDeg;    ///< initial bias uniform in +-this, per axis [rad/s]; 0.5 deg/s
  double gyro_bias_walk_rad_s_sqrt_s = 0.0;         ///< bias random walk [rad/s/sqrt(s)]; 0 = constant bias
  double acc_noise_m_s2 = 0.03;                     ///< white accelerometer noise, std per sample [m/s^2]
  double acc_bias_max_m_s2 = 0.0;                   ///< constant accelerometer bias uniform in +-this [m/s^2]
  double mag_noise_uT = 0.3;                        ///< white magnetometer noise, std per sample [uT]
};

/// Error state of one IMU; the random streams are independent of whether a magnetometer is recorded,
/// so a 6D and a 9D recording with the same seed carry identical gyro and accelerometer data.
class ImuNoise {
 public:
  ImuNoise(const ImuNoiseParams& params, uint64_t seed);

  /// Adds bias and noise to noise-free values; dt_s advances the bias random walk [s].
  /// Always consumes the same count of random numbers per call.
  ImuSample apply(const Vec3& gyr_rad_s, const Vec3& acc_m_s2, const Vec3& mag_uT, bool with_mag, double dt_s);

  /// Current gyro bias [rad/s] (the initial constant when there is no random walk).
  const Vec3& gyro_bias_rad_s() const { return gyro_bias_rad_s_; }
  const Vec3& acc_bias_m_s2() const { return acc_bias_m_s2_; }
  const ImuNoiseParams& params() const { return params_; }

 private:
  ImuNoiseParams params_;
  Rng rng_;
  Vec3 gyro_bias_rad_s_ = Vec3::Zero();
  Vec3 acc_bias_m_s2_ = Vec3::Zero();
};

}  // namespace elbowcal::sim
