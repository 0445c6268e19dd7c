// Smooth scalar trajectories the simulator builds its motion from. Everything is C-infinity except the
// start ramp, which is C2 (quintic smoothstep), so velocities and accelerations are continuous.
#pragma once

#include <array>
#include <cstddef>

namespace elbowcal::sim {

/// A value and its first two time derivatives.
struct Scalar3 {
  double value = 0.0;  ///< [unit]
  double rate = 0.0;   ///< [unit/s]
  double accel = 0.0;  ///< [unit/s^2]
};

/// Quintic smoothstep from 0 (t <= 0) to 1 (t >= duration_s): value, rate and acceleration are
/// continuous at both ends (C2), so motion starts without a jerk spike that no real arm makes.
Scalar3 smooth_ramp(double t_s, double duration_s);

/// Smooth window: 0 before start_s, smooth rise over edge_s, 1, smooth fall over edge_s, 0 from
/// start_s + duration_s on. edge_s is clamped to duration_s / 2.
double smooth_window(double t_s, double start_s, double duration_s, double edge_s);

/// Integral of smooth_window from -infinity to t_s (value [s]), with the window itself (rate) and its
/// derivative (accel [1/s]). Motion time s = t - this pauses a trajectory smoothly inside the window:
/// ds/dt = 1 - window, and after the window the trajectory resumes exactly where it stopped.
Scalar3 smooth_window_integral(double t_s, double start_s, double duration_s, double edge_s);

/// Sum of sines  sum_k amplitude_k * sin(2 pi freq_k t + phase_k).
struct MultiSine {
  static constexpr std::size_t kMaxTerms = 4;
  std::array<double, kMaxTerms> amplitude{};  ///< [unit]
  std::array<double, kMaxTerms> freq_hz{};    ///< [Hz]
  std::array<double, kMaxTerms> phase_rad{};  ///< [rad]
  std::size_t terms = 0;

  /// Value and derivatives at time t_s, with every frequency multiplied by `speed`.
  Scalar3 at(double t_s, double speed) const;
};

}  // namespace elbowcal::sim
