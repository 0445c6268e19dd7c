// The BROAD error metric (see ../shared/data/README.md):
//   q_err = q_est (x) q_ref^-1 (earth frame); total = 2 acos|w|, heading = 2 atan|z/w|,
//   inclination = 2 acos sqrt(w^2 + z^2); RMS over samples with movement and a finite reference.
#pragma once

#include <cstddef>
#include <vector>

#include "elbowcal/broad/trial.hpp"
#include "elbowcal/types.hpp"

namespace elbowcal::broad {

struct ErrorAnglesDeg {
  double total_deg = 0.0;
  double heading_deg = 0.0;
  double inclination_deg = 0.0;
};

/// Error of one estimate against one reference (both unit quaternions, sensor -> earth) [deg].
ErrorAnglesDeg error_angles_deg(const Quat& estimate, const Quat& reference);

struct TrialRmse {
  double total_deg = 0.0;
  double heading_deg = 0.0;
  double inclination_deg = 0.0;
  std::size_t samples = 0;  ///< samples that counted (movement and finite reference)
};

/// RMS of the errors over the counted samples. `estimates` must have trial.size() entries; samples
/// whose estimate is not finite count as counted samples with the error of the identity (never
/// silently dropped). samples == 0 (all fields 0) when nothing counted.
TrialRmse rmse(const std::vector<Quat>& estimates, const Trial& trial);

}  // namespace elbowcal::broad
