// The command-line options that state an input's units, shared by elbow-replay and elbow-convert so
// that both accept the same words and say the same thing about a bad one:
//   --gyro-unit rad/s|deg/s   --acc-unit m/s2|g   --time-unit s|ms|us
#pragma once

#include <string>
#include <string_view>

#include "elbowcal/recording/input_checks.hpp"

namespace elbowcal::recording {

/// The usage lines of the three options (each ends with a newline), for a tool's --help.
extern const char* const kUnitOptionsUsage;

/// True when `option` is one of the three unit options.
bool is_unit_option(std::string_view option);

/// Applies one unit option: `value` is its argument (nullptr when the command line ended before it).
/// Sets the unit in `units` and marks it given. False for a missing or unknown value; `error` then
/// says which values the option takes ("--gyro-unit must be rad/s or deg/s, not \"x\"").
bool apply_unit_option(std::string_view option, const std::string* value, InputUnits& units, std::string& error);

}  // namespace elbowcal::recording
