// Deterministic random numbers for the simulator. std::mt19937_64 is specified bit-exactly by the C++
// standard, but std::normal_distribution and std::uniform_real_distribution are not (libstdc++ and
// libc++ give different sequences), so the simulator derives its uniforms and normals itself.
#pragma once

#include <cstdint>
#include <random>

#include "elbowcal/types.hpp"

namespace elbowcal::sim {

/// SplitMix64 finaliser: spreads a user seed (often 0, 1, 2, ...) into well-mixed 64-bit seeds, so that
/// the simulator's independent streams (geometry, noise of IMU1, noise of IMU2) do not overlap.
uint64_t mix_seed(uint64_t seed, uint64_t stream);

/// One deterministic stream: uniforms from the top 53 bits of mt19937_64, normals by Marsaglia's polar
/// method (only sqrt and log, no trigonometry).
class Rng {
 public:
  explicit Rng(uint64_t seed) : engine_(seed) {}
  /// Uniform in [0, 1).
  double uniform01();
  /// Uniform in [lo, hi).
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform01(); }
  /// Standard normal N(0, 1).
  double normal();
  /// Three independent N(0, sigma^2) components.
  Vec3 normal3(double sigma);
  /// Uniform on the unit sphere.
  Vec3 unit_vector();
  /// Uniform over SO(3) (Shoemake's method).
  Quat rotation();
  /// Unit vector at a random angle in [0, max_angle_rad] from `axis` (uniform over the spherical cap's
  /// area for small caps), in a uniformly random direction around it.
  Vec3 tilted(const Vec3& axis, double max_angle_rad);

 private:
  std::mt19937_64 engine_;
  bool has_spare_ = false;  ///< the polar method makes normals in pairs; the second one waits here
  double spare_ = 0.0;
};

}  // namespace elbowcal::sim
