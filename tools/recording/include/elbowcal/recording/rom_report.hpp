// The range-of-motion summary (core RangeOfMotion) as text lines and as the JSON object "rom", for
// elbow-replay's summary, elbowd's end-of-session summary and its /status. Key names follow elbow-plot's
// rom_stats (flexion_min_deg ... pronation_p95_deg, tracking_s, flexion_repetitions).
#pragma once

#include <string>
#include <vector>

#include "elbowcal/range_of_motion.hpp"

namespace elbowcal::recording {

/// The object (without a key):
/// {"flexion_rows":..,"flexion_min_deg":..,..,"flexion_repetitions":..}.
/// Figures without rows are null.
std::string rom_json(const RangeOfMotionSummary& rom);

/// Human-readable lines, each starting with `indent`: flexion, pronation,
/// times, repetitions.
std::vector<std::string> rom_text_lines(const RangeOfMotionSummary& rom, const char* indent);

}  // namespace elbowcal::recording
