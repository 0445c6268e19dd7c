#include "elbowcal/recording/unit_options.hpp"

namespace elbowcal::recording {

const char* const kUnitOptionsUsage =
    "  --gyro-unit rad/s|deg/s  unit of gyr1_*, gyr2_* (default rad/s)\n"
    "  --acc-unit m/s2|g    unit of acc1_*, acc2_* (default m/s2)\n"
    "  --time-unit s|ms|us  unit of t (default s); the output's t is in seconds\n";

bool is_unit_option(std::string_view option) {
  return option == "--gyro-unit" || option == "--acc-unit" || option == "--time-unit";
}

namespace {

template <typename Unit>
bool set_unit(const std::string* value, Unit& unit, bool& given) {
  if (!value || !parse_unit(*value, unit)) return false;
  given = true;
  return true;
}

}  // namespace

bool apply_unit_option(std::string_view option, const std::string* value, InputUnits& units, std::string& error) {
  const char* values = nullptr;
  bool ok = false;
  if (option == "--gyro-unit") {
    values = "rad/s or deg/s";
    ok = set_unit(value, units.gyro, units.gyro_given);
  } else if (option == "--acc-unit") {
    values = "m/s2 or g";
    ok = set_unit(value, units.acc, units.acc_given);
  } else if (option == "--time-unit") {
    values = "s, ms or us";
    ok = set_unit(value, units.time, units.time_given);
  } else {
    error = "not a unit option: ";
    error += option;
    return false;
  }
  if (ok) return true;
  error.assign(option.data(), option.size());
  error += " must be ";
  error += values;
  error += ", not \"";
  if (value) error += *value;
  error += '"';
  return false;
}

}  // namespace elbowcal::recording
