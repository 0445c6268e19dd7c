// The replay's output: one row per input sample, as CSV or as newline-delimited JSON (the firmware's
// stream), formatted deterministically (std::to_chars, fixed decimals, locale independent) so that
// identical inputs give identical bytes. NaN/Inf is never printed: such a field is written empty
// (CSV) or null (JSON). Also the accuracy figures the replay summary computes against truth columns.
// Host-side only (allocates, does I/O). Format: docs/replay.md, "The output CSV".
#pragma once

#include <cmath>

#include <array>
#include <cstdint>
#include <cstdio>
#include <string>
#include <string_view>

#include "elbowcal/tracker.hpp"
#include "elbowcal/types.hpp"

namespace elbowcal::recording {

/// Output columns, in order.
constexpr std::array<const char*, 16> kOutputColumns = {
    "t",       "flexion_deg", "pronation_deg", "carrying_deg",       "axis1_x",
    "axis1_y", "axis1_z",     "axis2_x",       "axis2_y",            "axis2_z",
    "state",   "quality",     "hold",          "heading_offset_deg", "heading_rating",
    "heading_source",
};

/// Decimals of each number kind (fixed notation); a negative count writes the shortest form that
/// reads back to the same double (elbow-replay --full-precision). `t` is always written so, so it
/// equals the input's t.
struct OutputPrecision {
  int angle_decimals = 4;    ///< flexion/pronation/carrying/heading [deg]: 0.0001 deg
  int axis_decimals = 6;     ///< unit-vector components
  int quality_decimals = 4;  ///< quality and heading rating, 0..1
};

/// Everything one output row holds.
struct OutputRecord {
  TrackerOutput tracker;          ///< t, angles (if angles_valid), axes (if axes_valid), state, quality, hold
  bool t_valid = true;            ///< false: the input's t was nan/inf; t is written empty
  bool hold_valid = true;         ///< false: hold written empty
  bool heading_valid = false;     ///< heading_offset_deg available (issue 6; empty until the tracker gives it)
  double heading_offset_deg = 0.0;  ///< heading offset between the IMUs' earth frames [deg]
  bool heading_rating_valid = false;  ///< heading_rating available
  double heading_rating = 0.0;    ///< 0..1 confidence in heading_offset_deg
  const char* heading_rating_label = nullptr;  ///< if set, written instead of the number (categorical rating)
};

/// The output row for one tracker output, as elbow-replay and elbowd both write it: the heading
/// fields are filled only when the tracker has a delta estimate (6d), else written empty.
inline OutputRecord make_output_record(const TrackerOutput& out) {
  OutputRecord record;
  record.tracker = out;
  record.heading_valid = out.heading_valid && std::isfinite(out.heading_offset_deg);
  record.heading_offset_deg = out.heading_offset_deg;
  record.heading_rating_valid = out.heading_valid && std::isfinite(out.heading_rating);
  record.heading_rating = out.heading_rating;
  return record;
}

/// The cells of one output row, column by column (kOutputColumns): a number column holds its value
/// or NaN where the cell is written empty; a text column its text or nullptr where empty (number
/// there is NaN). heading_rating is a text column only when heading_rating_label is set. Both writers
/// (CSV, JSON lines) and the Python module read a row through this.
struct OutputCells {
  std::array<double, kOutputColumns.size()> number{};
  std::array<const char*, kOutputColumns.size()> text{};
  std::array<bool, kOutputColumns.size()> is_text{};
};
OutputCells output_cells(const OutputRecord& record);

enum class OutputFormat : uint8_t {
  csv,         ///< header row, then one comma-separated row per sample
  json_lines,  ///< one JSON object per line, same keys as the CSV columns, null for empty
};

/// Appends `value` with `decimals` fixed decimals; "-0.0000" is written "0.0000". Non-finite
/// values append nothing and return false.
bool append_fixed(std::string& out, double value, int decimals);
/// Appends the shortest decimal form that reads back to the same double. Non-finite: nothing, false.
bool append_shortest(std::string& out, double value);

class OutputCsvWriter {
 public:
  /// Does not take ownership of `out`.
  OutputCsvWriter(std::FILE* out, OutputFormat format, const OutputPrecision& precision = {});

  /// The CSV header line (without newline).
  static std::string header();
  /// Writes the header (CSV; nothing for JSON lines). False on a write error.
  bool write_header();
  /// Formats one record into an internal buffer; the view is valid until the next call.
  /// Includes the trailing '\n'. Does not allocate (the buffer is reserved at construction).
  std::string_view format(const OutputRecord& record);
  /// Formats and writes one record. False on a write error.
  bool write(const OutputRecord& record);
  /// Flushes; false if any write failed.
  bool finish();
  uint64_t rows_written() const { return rows_; }

 private:
  void field_number(bool valid, double value, int decimals);  ///< decimals < 0: shortest form
  void field_text(const char* text);
  void key(const char* name, bool& first);

  std::FILE* out_;
  OutputFormat format_;
  OutputPrecision precision_;
  std::string buffer_;
  uint64_t rows_ = 0;
  bool failed_ = false;
};

// ---------------------------------------------------------------------------------------------
// Accuracy against truth columns (the replay summary)

/// Sign-invariant angle between two axes [deg]: acos(|a.b| / (|a| |b|)), in [0, 90].
/// Returns 90 for a zero or non-finite vector (no information).
double axis_error_deg(const Vec3& estimate, const Vec3& truth);

/// Wraps an angle difference to [-180, 180) [deg].
double wrap_deg(double angle_deg);

/// RMSE and max |error| of one angle.
class ErrorStats {
 public:
  void add(double error_deg);
  uint64_t count() const { return count_; }
  double rmse_deg() const;     ///< 0 when empty
  double max_abs_deg() const { return max_abs_deg_; }

 private:
  uint64_t count_ = 0;
  double sum_sq_ = 0.0;
  double max_abs_deg_ = 0.0;
};

/// Finds the time from which both axes stay within a threshold of truth until the end.
class AxisConvergence {
 public:
  explicit AxisConvergence(double threshold_deg = 2.0) : threshold_deg_(threshold_deg) {}
  /// One row: `within` is computed from the errors (invalid axes count as outside).
  void add(double t_s, bool axes_valid, double flexion_error_deg, double pronation_error_deg);
  /// True when the last row was within and so was every row since since_t_s().
  bool within_now() const { return within_now_; }
  /// First time of the current unbroken run of within rows (valid when within_now()).
  double since_t_s() const { return since_t_s_; }
  uint64_t rows() const { return rows_; }

 private:
  double threshold_deg_;
  bool within_now_ = false;
  double since_t_s_ = 0.0;
  uint64_t rows_ = 0;
};

}  // namespace elbowcal::recording
