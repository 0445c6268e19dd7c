#include "elbowcal/sim/trajectory.hpp"

#include <algorithm>
#include <cmath>

#include "elbowcal/portable_math.hpp"
#include "elbowcal/types.hpp"

namespace elbowcal::sim {

Scalar3 smooth_ramp(double t_s, double duration_s) {
  Scalar3 out;
  if (t_s <= 0.0) return out;
  if (t_s >= duration_s) {
    out.value = 1.0;
    return out;
  }
  const double x = t_s / duration_s;
  const double x2 = x * x;
  const double x3 = x2 * x;
  const double one_minus = 1.0 - x;
  out.value = x3 * (10.0 - 15.0 * x + 6.0 * x2);
  out.rate = 30.0 * x2 * one_minus * one_minus / duration_s;
  out.accel = 60.0 * x * one_minus * (1.0 - 2.0 * x) / (duration_s * duration_s);
  return out;
}

double smooth_window(double t_s, double start_s, double duration_s, double edge_s) {
  if (duration_s <= 0.0) return 0.0;
  const double edge = std::min(edge_s, 0.5 * duration_s);
  const double rel = t_s - start_s;
  if (rel <= 0.0 || rel >= duration_s) return 0.0;
  if (edge <= 0.0) return 1.0;
  const double rise = smooth_ramp(rel, edge).value;
  const double fall = smooth_ramp(duration_s - rel, edge).value;
  return std::min(rise, fall);
}

Scalar3 smooth_window_integral(double t_s, double start_s, double duration_s, double edge_s) {
  Scalar3 out;
  if (duration_s <= 0.0) return out;
  const double edge = std::max(0.0, std::min(edge_s, 0.5 * duration_s));
  const double rel = t_s - start_s;
  // Integral of the quintic smoothstep from 0 to x: 2.5 x^4 - 3 x^5 + x^6 (= 1/2 at x = 1).
  auto step_integral = [](double x) { return x * x * x * x * (2.5 - 3.0 * x + x * x); };
  if (rel <= 0.0) return out;
  if (rel >= duration_s) {
    out.value = duration_s - edge;
    return out;
  }
  if (edge > 0.0 && rel < edge) {
    const Scalar3 w = smooth_ramp(rel, edge);
    out.value = edge * step_integral(rel / edge);
    out.rate = w.value;
    out.accel = w.rate;
    return out;
  }
  const double to_end = duration_s - rel;
  if (edge > 0.0 && to_end < edge) {
    const Scalar3 w = smooth_ramp(to_end, edge);
    out.value = (duration_s - edge) - edge * step_integral(to_end / edge);
    out.rate = w.value;
    out.accel = -w.rate;
    return out;
  }
  out.value = 0.5 * edge + (rel - edge);
  out.rate = 1.0;
  return out;
}

Scalar3 MultiSine::at(double t_s, double speed) const {
  Scalar3 out;
  for (std::size_t k = 0; k < terms && k < kMaxTerms; ++k) {
    // Phase reduced to whole cycles first: small arguments keep sin/cos accurate over long recordings.
    const double cycles = freq_hz[k] * speed * t_s;
    const double arg = 2.0 * kPi * (cycles - std::floor(cycles)) + phase_rad[k];
    const double w = 2.0 * kPi * freq_hz[k] * speed;
    double s = 0.0;
    double c = 0.0;
    portable_sincos_sim(arg, s, c);
    out.value += amplitude[k] * s;
    out.rate += amplitude[k] * w * c;
    out.accel -= amplitude[k] * w * w * s;
  }
  return out;
}

}  // namespace elbowcal::sim
