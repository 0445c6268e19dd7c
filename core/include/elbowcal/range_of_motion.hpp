// Range of motion over a session: per angle the minimum, maximum, range and 5th/95th percentiles of the rows
// that have that angle, the time tracking and with angles, and the flexion repetitions. Streaming and
// fixed-size (no heap), so elbowd can keep it for a session of any length; elbow-replay, elbowd's
// end-of-session summary, its /status and the Python module all use this one definition.
//
// Percentiles follow numpy's default (linear interpolation between order statistics); the order statistics
// come from a histogram of kBinWidth_deg bins, so they are exact to half a bin (0.005 deg). The minimum and
// maximum are exact.
//
// Repetitions are flexion peaks whose prominence is at least repetition_prominence_deg: the peak minus the
// higher of the lowest points between it and the nearest higher sample on either side. Counted with a
// hysteresis (zig-zag) detector, which confirms exactly those peaks: a rise of at least the prominence from
// the lowest point since the last confirmed peak, then a fall of at least the prominence before a higher
// sample (two equal peaks without such a dip between them count once). A row without flexion ends a run, as
// in elbow-plot.
#pragma once

#include <array>
#include <cstdint>
#include <limits>

#include "elbowcal/tracker_types.hpp"

namespace elbowcal {

/// One angle over the rows that have it. With rows == 0 every figure is NaN.
struct AngleRange {
  uint64_t rows = 0;                                            ///< rows with this angle [count]
  double min_deg = std::numeric_limits<double>::quiet_NaN();    ///< lowest angle [deg]
  double max_deg = std::numeric_limits<double>::quiet_NaN();    ///< highest angle [deg]
  double range_deg = std::numeric_limits<double>::quiet_NaN();  ///< max_deg - min_deg [deg]
  double p5_deg = std::numeric_limits<double>::quiet_NaN();     ///< 5th percentile [deg], to 0.005
  double p95_deg = std::numeric_limits<double>::quiet_NaN();    ///< 95th percentile [deg], to 0.005
};

struct RangeOfMotionSummary {
  AngleRange flexion;
  AngleRange pronation;
  double tracking_s = 0.0;                  ///< time in state tracking [s]
  double with_angles_s = 0.0;               ///< time with flexion or pronation (or both) [s]
  double duration_s = 0.0;                  ///< time of all rows added [s]
  uint32_t flexion_repetitions = 0;         ///< flexion peaks of at least repetition_prominence_deg
  double repetition_prominence_deg = 20.0;  ///< the prominence a repetition needs [deg]
};

struct RangeOfMotionParams {
  /// Prominence a flexion peak needs to count as a repetition [deg], default 20
  /// (a deliberate bend; well above the few degrees of tremor and soft-tissue
  /// wobble at a held angle).
  double repetition_prominence_deg = 20.0;
};

/// Percentiles of one angle from a fixed histogram, with the exact extremes.
class AngleDistribution {
 public:
  static constexpr double kLow_deg = -180.0;     ///< lowest bin's lower edge [deg]
  static constexpr double kBinWidth_deg = 0.01;  ///< bin width [deg]
  static constexpr int kBins = 36001;            ///< covers [-180, 180] deg; beyond: the end bins

  void add(double angle_deg);
  void reset();
  /// The summary of what was added (NaN figures without rows).
  AngleRange range() const;

 private:
  /// The k-th smallest value (0-based): the exact extreme at either end,
  /// otherwise its bin's centre.
  double order_statistic(uint64_t k) const;
  double percentile(double p) const;

  std::array<uint32_t, kBins> counts_{};
  uint64_t rows_ = 0;
  double min_deg_ = 0.0;
  double max_deg_ = 0.0;
};

/// Flexion repetitions: peaks of at least the prominence, per run of rows with
/// flexion.
class RepetitionCounter {
 public:
  explicit RepetitionCounter(double prominence_deg = 20.0) : prominence_deg_(prominence_deg) {}
  void add(double flexion_deg);
  /// A row without flexion: the run ends, a pending peak is not counted.
  void break_run();
  void reset();
  uint32_t count() const { return count_; }
  double prominence_deg() const { return prominence_deg_; }

 private:
  double prominence_deg_;
  bool in_run_ = false;
  bool rising_seen_ = false;  ///< a rise of the prominence happened: now waiting for the fall
  double low_deg_ = 0.0;      ///< lowest value since the last confirmed peak (or the run's start)
  double high_deg_ = 0.0;     ///< highest value of the pending peak
  uint32_t count_ = 0;
};

/// A sum of many small steps without the rounding drift of plain addition
/// (Neumaier).
struct CompensatedSum {
  double sum = 0.0;
  double compensation = 0.0;
  void add(double x);
  double value() const { return sum + compensation; }
};

class RangeOfMotion {
 public:
  explicit RangeOfMotion(const RangeOfMotionParams& params = {});
  /// One output row, dt_s the time it stands for (the sample period) [s].
  void add(const TrackerOutput& out, double dt_s);
  RangeOfMotionSummary summary() const;
  void reset();

 private:
  RangeOfMotionParams params_;
  AngleDistribution flexion_;
  AngleDistribution pronation_;
  RepetitionCounter repetitions_;
  CompensatedSum tracking_s_;
  CompensatedSum with_angles_s_;
  CompensatedSum duration_s_;
};

/// Whether a row prints each angle (the output CSV's rule: an empty cell
/// otherwise).
inline bool has_flexion(const TrackerOutput& out) { return out.angles_valid && out.flexion_observed; }
inline bool has_pronation(const TrackerOutput& out) { return out.angles_valid && out.pronation_observed; }

}  // namespace elbowcal
