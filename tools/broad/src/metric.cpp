#include "elbowcal/broad/metric.hpp"

#include <algorithm>
#include <cmath>

namespace elbowcal::broad {

ErrorAnglesDeg error_angles_deg(const Quat& estimate, const Quat& reference) {
  const Quat e = estimate * reference.conjugate();  // q_est (x) q_ref^-1 (unit: inverse = conjugate)
  const double n = e.norm();
  const double w = e.w() / n;
  const double z = e.z() / n;
  ErrorAnglesDeg out;
  out.total_deg = 2.0 * std::acos(std::min(1.0, std::fabs(w))) * kDegPerRad;
  out.heading_deg = 2.0 * std::atan2(std::fabs(z), std::fabs(w)) * kDegPerRad;  // 2 atan|z/w|, w = 0 safe
  out.inclination_deg = 2.0 * std::acos(std::min(1.0, std::sqrt(w * w + z * z))) * kDegPerRad;
  return out;
}

TrialRmse rmse(const std::vector<Quat>& estimates, const Trial& trial) {
  TrialRmse out;
  double sum_total = 0.0, sum_heading = 0.0, sum_incl = 0.0;
  const std::size_t n = std::min(estimates.size(), trial.size());
  for (std::size_t i = 0; i < n; ++i) {
    if (trial.movement[i] == 0 || !trial.opt_quat[i].coeffs().allFinite()) continue;
    const Quat& est = estimates[i].coeffs().allFinite() ? estimates[i] : Quat::Identity();
    const ErrorAnglesDeg e = error_angles_deg(est, trial.opt_quat[i]);
    sum_total += e.total_deg * e.total_deg;
    sum_heading += e.heading_deg * e.heading_deg;
    sum_incl += e.inclination_deg * e.inclination_deg;
    ++out.samples;
  }
  if (out.samples > 0) {
    const double inv = 1.0 / static_cast<double>(out.samples);
    out.total_deg = std::sqrt(sum_total * inv);
    out.heading_deg = std::sqrt(sum_heading * inv);
    out.inclination_deg = std::sqrt(sum_incl * inv);
  }
  return out;
}

}  // namespace elbowcal::broad
