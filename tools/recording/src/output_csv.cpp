#include "elbowcal/recording/output_csv.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>

namespace elbowcal::recording {

bool append_fixed(std::string& out, double value, int decimals) {
  if (!std::isfinite(value)) return false;
  char buf[64];
  // |value| up to 1e308 with up to 17 decimals would not fit: such values are not angles or axes;
  // fall back to the shortest form rather than truncating.
  const auto result = std::to_chars(buf, buf + sizeof buf, value, std::chars_format::fixed, decimals);
  if (result.ec != std::errc()) return append_shortest(out, value);
  std::string_view text(buf, static_cast<std::size_t>(result.ptr - buf));
  if (text.front() == '-' &&
      text.find_first_not_of("0.", 1) == std::string_view::npos) {
    text.remove_prefix(1);  // "-0.0000" -> "0.0000": the sign of a rounded zero means nothing
  }
  out.append(text);
  return true;
}

bool append_shortest(std::string& out, double value) {
  if (!std::isfinite(value)) return false;
  char buf[64];
  const auto result = std::to_chars(buf, buf + sizeof buf, value);
  if (result.ec != std::errc()) return false;
  out.append(buf, static_cast<std::size_t>(result.ptr - buf));
  return true;
}

OutputCsvWriter::OutputCsvWriter(std::FILE* out, OutputFormat format, const OutputPrecision& precision)
    : out_(out), format_(format), precision_(precision) {
  // A row is at most 16 fields of at most 64 characters: formatting never reallocates.
  buffer_.reserve(kOutputColumns.size() * 72 + 64);
}

std::string OutputCsvWriter::header() {
  std::string h;
  for (std::size_t i = 0; i < kOutputColumns.size(); ++i) {
    if (i) h += ',';
    h += kOutputColumns[i];
  }
  return h;
}

bool OutputCsvWriter::write_header() {
  if (format_ != OutputFormat::csv) return !failed_;
  const std::string h = header() + "\n";
  if (std::fwrite(h.data(), 1, h.size(), out_) != h.size()) failed_ = true;
  return !failed_;
}

void OutputCsvWriter::key(const char* name, bool& first) {
  if (!first) buffer_ += ',';
  first = false;
  if (format_ == OutputFormat::json_lines) {
    buffer_ += '"';
    buffer_ += name;
    buffer_ += "\":";
  }
}

void OutputCsvWriter::field_number(bool valid, double value, int decimals) {
  const std::size_t before = buffer_.size();
  const bool written = valid && (decimals < 0 ? append_shortest(buffer_, value)
                                              : append_fixed(buffer_, value, decimals));
  if (!written) {
    buffer_.resize(before);
    if (format_ == OutputFormat::json_lines) buffer_ += "null";
  }
}

void OutputCsvWriter::field_text(const char* text) {
  if (!text) {
    if (format_ == OutputFormat::json_lines) buffer_ += "null";
    return;
  }
  // Our labels are plain identifiers; nothing to escape.
  if (format_ == OutputFormat::json_lines) buffer_ += '"';
  buffer_ += text;
  if (format_ == OutputFormat::json_lines) buffer_ += '"';
}

OutputCells output_cells(const OutputRecord& record) {
  const TrackerOutput& o = record.tracker;
  constexpr double kEmpty = std::numeric_limits<double>::quiet_NaN();
  OutputCells c;
  c.number.fill(kEmpty);
  std::size_t col = 0;
  auto number = [&](bool valid, double value) {
    c.number[col++] = valid && std::isfinite(value) ? value : kEmpty;
  };
  auto text = [&](const char* value) {
    c.is_text[col] = true;
    c.text[col++] = value;
  };
  number(record.t_valid, o.t_s);
  number(o.angles_valid && o.flexion_observed, o.flexion_deg);
  number(o.angles_valid && o.pronation_observed, o.pronation_deg);
  number(o.angles_valid && o.flexion_observed && o.pronation_observed, o.carrying_deg);
  for (int i = 0; i < 3; ++i) number(o.axes_valid, o.flexion_axis_upper[i]);
  for (int i = 0; i < 3; ++i) number(o.axes_valid, o.pronation_axis_fore[i]);
  text(to_string(o.state));
  number(true, o.quality);
  text(record.hold_valid ? to_string(o.hold) : nullptr);
  number(record.heading_valid, record.heading_offset_deg);
  if (record.heading_rating_label) {
    text(record.heading_rating_label);
  } else {
    number(record.heading_rating_valid, record.heading_rating);
  }
  text(to_string(o.heading_source));
  return c;
}

std::string_view OutputCsvWriter::format(const OutputRecord& record) {
  // Decimals per column (kOutputColumns): t shortest, angles, axes, quality, heading.
  const int a = precision_.angle_decimals;
  const int x = precision_.axis_decimals;
  const int q = precision_.quality_decimals;
  const std::array<int, kOutputColumns.size()> decimals = {-1, a, a, a, x, x, x, x, x, x, 0, q, 0, a, q, 0};
  const OutputCells cells = output_cells(record);
  buffer_.clear();
  const bool json = format_ == OutputFormat::json_lines;
  if (json) buffer_ += '{';
  bool first = true;
  for (std::size_t col = 0; col < kOutputColumns.size(); ++col) {
    key(kOutputColumns[col], first);
    if (cells.is_text[col]) {
      field_text(cells.text[col]);
    } else {
      field_number(true, cells.number[col], decimals[col]);
    }
  }
  if (json) buffer_ += '}';
  buffer_ += '\n';
  return buffer_;
}

bool OutputCsvWriter::write(const OutputRecord& record) {
  const std::string_view line = format(record);
  if (std::fwrite(line.data(), 1, line.size(), out_) != line.size()) failed_ = true;
  ++rows_;
  return !failed_;
}

bool OutputCsvWriter::finish() {
  if (std::fflush(out_) != 0 || std::ferror(out_)) failed_ = true;
  return !failed_;
}

// ---------------------------------------------------------------------------------------------

double axis_error_deg(const Vec3& estimate, const Vec3& truth) {
  const double ne = estimate.norm();
  const double nt = truth.norm();
  if (!(std::isfinite(ne) && std::isfinite(nt) && ne > 0.0 && nt > 0.0)) return 90.0;
  double c = std::abs(estimate.dot(truth)) / (ne * nt);
  if (!std::isfinite(c)) return 90.0;
  c = std::min(c, 1.0);
  return std::acos(c) * kDegPerRad;
}

double wrap_deg(double angle_deg) {
  if (!std::isfinite(angle_deg)) return angle_deg;
  double w = std::fmod(angle_deg + 180.0, 360.0);
  if (w < 0.0) w += 360.0;
  return w - 180.0;
}

void ErrorStats::add(double error_deg) {
  if (!std::isfinite(error_deg)) return;
  ++count_;
  sum_sq_ += error_deg * error_deg;
  max_abs_deg_ = std::max(max_abs_deg_, std::abs(error_deg));
}

double ErrorStats::rmse_deg() const {
  return count_ ? std::sqrt(sum_sq_ / static_cast<double>(count_)) : 0.0;
}

void AxisConvergence::add(double t_s, bool axes_valid, double flexion_error_deg,
                          double pronation_error_deg) {
  ++rows_;
  const bool within = axes_valid && flexion_error_deg <= threshold_deg_ &&
                      pronation_error_deg <= threshold_deg_;
  if (within && !within_now_) since_t_s_ = t_s;
  within_now_ = within;
}

}  // namespace elbowcal::recording
