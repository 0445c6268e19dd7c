// Pairs the upper-arm and forearm series by time into the recording's rows, resampling where the two
// do not share sample times (docs/convert.md, "Pairing and resampling"):
//
// - Only the common span of the two is kept (the later start to the earlier end), with a message.
// - Time base: the upper IMU's own sample times (its values as read), or, with a rate given, a
//   uniform grid from the span's start. The other series (or both, on the grid) are linearly
//   interpolated onto it, every component of gyro, accelerometer and magnetometer alike. A sample
//   that falls exactly on a source sample takes its values unchanged.
// - Nothing is interpolated across a gap (a step over gap_threshold_s): rows there are left out, so
//   the recording keeps the gap and elbow-replay starts its tracker afresh after it. Smaller holes
//   (dropped samples) are bridged, with a warning.
// - Output t is in seconds from the first row (t = 0).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "elbowcal/convert/imu_series.hpp"
#include "elbowcal/types.hpp"

namespace elbowcal::convert {

struct PairingOptions {
  double rate_hz = 0.0;     ///< > 0: a uniform grid at this rate; 0: the upper IMU's sample times
  bool align_start = false; ///< shift the forearm's clock so both series start together
};

struct PairingResult {
  std::vector<PairedSample> rows;
  double t0_s = 0.0;                  ///< the source time (upper's clock) of output t = 0
  double span_start_s = 0.0, span_end_s = 0.0;  ///< the common span on the upper's clock
  double upper_rate_hz = 0.0, fore_rate_hz = 0.0;  ///< 1 / median period
  bool resampled = false;             ///< some values were interpolated (not all on source samples)
  uint64_t rows_in_gaps = 0;          ///< time-base samples left out because of a gap
  std::vector<std::string> warnings;
  std::vector<std::string> notes;     ///< how it was done, for the summary and the header comments
};

/// Linear interpolation of `series` at `t_s`. `cursor` is the index to search from (queries in
/// increasing time reuse it). False when t_s is outside the series or the two samples around it are
/// more than `max_step_s` apart (a gap). Exactly on a sample: that sample's values, and `on_sample`
/// (when given) is set true.
bool interpolate(const ImuSeries& series, double t_s, double max_step_s, std::size_t& cursor, ImuSample& out,
                 bool* on_sample = nullptr);

/// False when the series do not overlap or one is empty; `error` says why, naming the files.
bool pair_series(const ImuSeries& upper, const ImuSeries& fore, const PairingOptions& options, PairingResult& out,
                 std::string& error);

}  // namespace elbowcal::convert
