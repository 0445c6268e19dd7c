// Reader of a generic delimited file with the columns and units named by options: one time column,
// and for each IMU wanted from this file three gyro, three accelerometer and optionally three
// magnetometer columns, by header name. One file may hold both IMUs (one time column) or one.
#pragma once

#include <array>
#include <cstddef>
#include <string>
#include <vector>

#include "elbowcal/convert/imu_series.hpp"
#include "elbowcal/recording/input_checks.hpp"

namespace elbowcal::convert {

struct SensorColumns {
  std::array<std::string, 3> gyr;
  std::array<std::string, 3> acc;
  bool has_mag = false;
  std::array<std::string, 3> mag;
};

struct GenericOptions {
  char delimiter = ',';
  std::size_t skip_lines = 0;          ///< lines before the header that are skipped, whatever they hold
  recording::InputUnits units;         ///< --gyro-unit, --acc-unit, --time-unit
};

/// Reads `path`: '#' comment lines and blank lines are skipped, the header is the first other line
/// after `skip_lines`. Returns one series per entry of `sensors`, sharing the time column. False
/// on any error; `error` names the file, line and column (or the missing header names).
bool read_generic(const std::string& path, const std::string& time_column, const std::vector<SensorColumns>& sensors,
                  const GenericOptions& options, std::vector<ImuSeries>& out, std::string& error,
                  std::vector<std::string>& warnings);

/// Parses "A,B,C" (three header names) into `out`; false unless exactly three non-empty names.
bool parse_column_triple(const std::string& text, std::array<std::string, 3>& out);

}  // namespace elbowcal::convert
