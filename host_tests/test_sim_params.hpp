// Simulator parameters shared by the simulator's tests.
#pragma once

#include <cstdint>

#include "elbowcal/sim/arm_simulator.hpp"

namespace elbowcal::test {

/// The seed's arm and motion with every sensor error off (noise, bias): the samples are the physics.
inline sim::SimParams noise_free(uint64_t seed, double duration_s = 20.0) {
  sim::SimParams p;
  p.seed = seed;
  p.duration_s = duration_s;
  p.noise.gyro_noise_rad_s = 0.0;
  p.noise.gyro_bias_max_rad_s = 0.0;
  p.noise.acc_noise_m_s2 = 0.0;
  p.noise.mag_noise_uT = 0.0;
  return p;
}

}  // namespace elbowcal::test
