#include "elbowcal/sim/imu_noise.hpp"

#include <cmath>

namespace elbowcal::sim {

ImuNoise::ImuNoise(const ImuNoiseParams& params, uint64_t seed) : params_(params), rng_(seed) {
  for (int i = 0; i < 3; ++i) gyro_bias_rad_s_[i] = rng_.uniform(-1.0, 1.0) * params_.gyro_bias_max_rad_s;
  for (int i = 0; i < 3; ++i) acc_bias_m_s2_[i] = rng_.uniform(-1.0, 1.0) * params_.acc_bias_max_m_s2;
}

ImuSample ImuNoise::apply(const Vec3& gyr_rad_s, const Vec3& acc_m_s2, const Vec3& mag_uT, bool with_mag,
                          double dt_s) {
  ImuSample s;
  s.gyr_rad_s = gyr_rad_s + gyro_bias_rad_s_ + rng_.normal3(params_.gyro_noise_rad_s);
  s.acc_m_s2 = acc_m_s2 + acc_bias_m_s2_ + rng_.normal3(params_.acc_noise_m_s2);
  const Vec3 mag_noise = rng_.normal3(params_.mag_noise_uT);
  s.has_mag = with_mag;
  s.mag = with_mag ? Vec3(mag_uT + mag_noise) : Vec3::Zero();
  // The walk is drawn every call (even when zero) so the stream stays aligned across settings.
  const Vec3 walk = rng_.normal3(1.0);
  if (params_.gyro_bias_walk_rad_s_sqrt_s > 0.0 && dt_s > 0.0) {
    gyro_bias_rad_s_ += walk * (params_.gyro_bias_walk_rad_s_sqrt_s * std::sqrt(dt_s));
  }
  return s;
}

}  // namespace elbowcal::sim
