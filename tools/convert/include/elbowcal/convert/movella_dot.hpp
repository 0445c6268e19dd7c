// Reader of a Movella DOT (formerly Xsens DOT) CSV export, one file per sensor, as written by the
// Movella DOT SDK's logger and the Movella DOT app (layout and sources: docs/convert.md):
//
//   sep=,
//   DeviceTag:,<tag>,,,,...            key/value lines: FirmwareVersion, AppVersion, SyncStatus,
//   ...                                OutputRate, FilterProfile, Measurement Mode, StartTime
//   Movella Technologies B. V. 2005-2023,,...
//   <blank>
//   PacketCounter,SampleTimeFine,...,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z[,Mag_X,Mag_Y,Mag_Z][,...]
//   1, 2268972329, ...                 values separated by ", "
//
// SampleTimeFine is the sensor's clock in µs, an unsigned 32-bit counter that wraps every 2^32 µs
// (71.6 min); it is unwrapped here. Acc_* is the calibrated specific force in m/s^2 (+g up at rest,
// as the recording format), Gyr_* the rate in deg/s (converted to rad/s), Mag_* in arbitrary units.
// Orientation (Quat_*, Euler_*), FreeAcc_*, dq/dv, Status and other columns are not used.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "elbowcal/convert/imu_series.hpp"

namespace elbowcal::convert {

/// SampleTimeFine's range: it wraps from 2^32 - 1 to 0 [µs].
constexpr uint64_t kSampleTimeFineRange_us = 4294967296ULL;

struct DotFile {
  ImuSeries series;                ///< t_s: unwrapped SampleTimeFine from the first row, in s
  std::string device_tag;          ///< the key/value lines before the column row (empty if absent)
  std::string sync_status;         ///< "Synced", "Un-synced" or empty
  std::string output_rate;         ///< "60Hz", ...
  std::string measurement_mode;
  uint64_t first_sample_time_fine_us = 0;  ///< the raw value on the first data row
  uint32_t wraps = 0;              ///< how often SampleTimeFine wrapped
  uint64_t first_wrap_line = 0;
  bool last_line_cut = false;      ///< the last line had no newline and did not parse: left out
};

struct DotOptions {
  bool use_mag = true;  ///< false: Mag_* ignored even when present
};

/// Reads one export. False on any error; `error` then names the file, line and column.
/// Findings that do not stop the conversion go to `warnings`.
bool read_dot(const std::string& path, const DotOptions& options, DotFile& out, std::string& error,
              std::vector<std::string>& warnings);

/// Unwraps a 32-bit µs counter: `raw` follows `previous_raw` (both < 2^32). Adds one period to
/// `epoch_us` when the counter went from near 2^32 back to near 0. Returns false for a step back
/// that is no wrap (a time that goes backwards) or a repeated value.
bool unwrap_sample_time_fine(uint64_t previous_raw, uint64_t raw, uint64_t& epoch_us, bool& wrapped);

}  // namespace elbowcal::convert

namespace elbowcal::convert {

/// Puts `other` on `reference`'s clock. read_dot() counts each file's time from its own first sample;
/// two synchronized sensors share one SampleTimeFine clock, so `other` is moved by the difference of
/// the two first SampleTimeFine values, taken across a wrap when one export starts just before it and
/// the other just after (the difference is brought within half a wrap period). Returns it [µs].
int64_t put_on_clock_of(const DotFile& reference, DotFile& other);

}  // namespace elbowcal::convert
