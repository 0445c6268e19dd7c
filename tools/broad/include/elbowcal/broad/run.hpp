// Runs OrientationFilter<T> over a BROAD trial.
#pragma once

#include <cstdint>
#include <vector>

#include "elbowcal/broad/trial.hpp"
#include "elbowcal/orientation_filter.hpp"

namespace elbowcal::broad {

enum class ScalarKind : uint8_t { float32, float64, fixed };
const char* to_string(ScalarKind k);

/// Orientation estimate for every sample of the trial (9D uses the magnetometer, 6D does not).
/// Sample period = 1 / trial.sampling_rate_hz. For ScalarKind::fixed, `saturations` (if given) receives
/// the number of fixed-point saturation events during the run.
std::vector<Quat> run_filter(const Trial& trial, const OrientationFilterParams& params, bool nine_d,
                             ScalarKind scalar, uint64_t* saturations = nullptr);

}  // namespace elbowcal::broad
