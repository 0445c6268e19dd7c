// One IMU's samples as read from a vendor or generic file, in SI units (s, rad/s, m/s^2; the
// magnetometer in the file's own unit), with the line each came from so that later findings (gaps,
// the common span) can name it. elbow-convert reads whole files into memory: about 100 bytes a sample.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "elbowcal/types.hpp"

namespace elbowcal::convert {

struct SeriesSample {
  double t_s = 0.0;          ///< time [s] on the file's clock (DOT: SampleTimeFine unwrapped)
  Vec3 gyr_rad_s = Vec3::Zero();
  Vec3 acc_m_s2 = Vec3::Zero();
  Vec3 mag = Vec3::Zero();   ///< the file's unit (DOT: a.u.); only its direction is used
  uint64_t line = 0;         ///< 1-based line in the file
};

struct ImuSeries {
  std::string file;                ///< the path, for messages
  std::string time_column;         ///< its header name ("SampleTimeFine", "t"), for messages
  std::size_t time_column_number = 0;  ///< 1-based
  bool has_mag = false;
  std::vector<SeriesSample> samples;   ///< strictly increasing t_s
  std::vector<std::string> notes;      ///< what the file's header said (DOT: DeviceTag, SyncStatus, ...)
};

/// Sample period statistics of a series: the median step and the steps that stand out.
struct SeriesTiming {
  double median_period_s = 0.0;   ///< 0 with fewer than two samples
  uint64_t dropped_steps = 0;     ///< steps over 1.5 median periods (samples missing), bridged or not
  uint64_t first_dropped_line = 0;
  uint64_t gaps = 0;              ///< steps over gap_threshold_s(): left as gaps, never interpolated
  uint64_t first_gap_line = 0;
  double first_gap_s = 0.0;       ///< length of the first gap [s]
};

/// A step above this is a gap: nothing is interpolated across it, and elbow-replay starts its
/// tracker afresh after it (the replay's own rule: max(0.5 s, 10 median periods)).
double gap_threshold_s(double median_period_s);

SeriesTiming timing(const ImuSeries& series);

}  // namespace elbowcal::convert
