#include "elbowcal/convert/movella_dot.hpp"

#include <array>
#include <charconv>
#include <cmath>
#include <memory>

#include "elbowcal/convert/text_table.hpp"

namespace elbowcal::convert {

namespace {

constexpr std::size_t kNone = static_cast<std::size_t>(-1);
/// Status bits FL_ClipAccX..Z, FL_ClipGyrX..Z: the accelerometer or gyro was out of range.
constexpr unsigned kStatusClipAccGyr = 0x003F;

std::size_t find_column(const std::vector<std::string>& names, const char* name) {
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (names[i] == name) return i;
  }
  return kNone;
}

bool parse_u64(const std::string& text, uint64_t& out) {
  if (text.empty()) return false;
  const auto r = std::from_chars(text.data(), text.data() + text.size(), out);
  return r.ec == std::errc() && r.ptr == text.data() + text.size();
}

std::string at_line(const std::string& file, uint64_t line) {
  std::string s = file;
  s += ':';
  s += std::to_string(line);
  s += ": ";
  return s;
}

}  // namespace

bool unwrap_sample_time_fine(uint64_t previous_raw, uint64_t raw, uint64_t& epoch_us, bool& wrapped) {
  wrapped = false;
  if (raw > previous_raw) return true;
  // A wrap goes from near the top of the range to near 0: a step back of more than half the range.
  if (previous_raw - raw > kSampleTimeFineRange_us / 2) {
    epoch_us += kSampleTimeFineRange_us;
    wrapped = true;
    return true;
  }
  return false;
}

bool read_dot(const std::string& path, const DotOptions& options, DotFile& out, std::string& error,
              std::vector<std::string>& warnings) {
  out = DotFile{};
  out.series.file = path;
  std::unique_ptr<TextLines> lines = TextLines::open(path, error);
  if (!lines) return false;
  char delimiter = ',';
  std::string line;
  std::vector<std::string> names;
  uint64_t header_line = 0;
  while (lines->next(line)) {
    if (line.rfind("sep=", 0) == 0 && line.size() == 5) {
      delimiter = line[4];
      continue;
    }
    std::vector<std::string> fields = split_fields(line, delimiter);
    if (find_column(fields, "SampleTimeFine") != kNone) {
      names = std::move(fields);
      header_line = lines->line_number();
      break;
    }
    // "Key:,Value,,,": the export's settings.
    if (!fields.empty() && fields[0].size() > 1 && fields[0].back() == ':') {
      std::string key = fields[0].substr(0, fields[0].size() - 1);
      while (!key.empty() && key.back() == ' ') key.pop_back();
      const std::string value = fields.size() > 1 ? fields[1] : std::string();
      if (key == "DeviceTag") out.device_tag = value;
      if (key == "SyncStatus") out.sync_status = value;
      if (key == "OutputRate") out.output_rate = value;
      if (key == "Measurement Mode") out.measurement_mode = value;
      if (!value.empty()) out.series.notes.push_back(key + " " + value);
    }
  }
  if (!lines->error().empty()) {
    error = lines->error();
    return false;
  }
  if (!header_line) {
    error = path;
    error += ": no column row naming SampleTimeFine: not a Movella DOT CSV export (for other files use "
             "elbow-convert csv with --time and the column options)";
    return false;
  }

  const std::size_t time_col = find_column(names, "SampleTimeFine");
  const char* const kAcc[3] = {"Acc_X", "Acc_Y", "Acc_Z"};
  const char* const kGyr[3] = {"Gyr_X", "Gyr_Y", "Gyr_Z"};
  const char* const kMag[3] = {"Mag_X", "Mag_Y", "Mag_Z"};
  std::array<std::size_t, 3> acc{}, gyr{}, mag{};
  std::string missing;
  auto need = [&](const char* name) {
    const std::size_t index = find_column(names, name);
    if (index == kNone) {
      if (!missing.empty()) missing += ", ";
      missing += name;
    }
    return index;
  };
  for (int k = 0; k < 3; ++k) acc[k] = need(kAcc[k]);
  for (int k = 0; k < 3; ++k) gyr[k] = need(kGyr[k]);
  for (int k = 0; k < 3; ++k) mag[k] = find_column(names, kMag[k]);
  if (!missing.empty()) {
    error = at_line(path, header_line);
    error += "no ";
    error += missing;
    error += " column";
    error += missing.find(',') != std::string::npos ? "s" : "";
    error += ": the tracker needs the calibrated rates (Acc_* in m/s^2, Gyr_* in deg/s)";
    if (!out.measurement_mode.empty()) {
      error += "; this export's Measurement Mode is \"";
      error += out.measurement_mode;
      error += '"';
    }
    error += ". Export with a mode that has them (Rate quantities, Custom mode 5, or a recording export "
             "with Acceleration and Angular velocity)";
    return false;
  }
  const bool mag_present = mag[0] != kNone && mag[1] != kNone && mag[2] != kNone;
  if (!mag_present && (mag[0] != kNone || mag[1] != kNone || mag[2] != kNone)) {
    warnings.push_back(at_line(path, header_line) + "only some of Mag_X, Mag_Y, Mag_Z: the magnetometer is left out");
  }
  out.series.has_mag = mag_present && options.use_mag;
  out.series.time_column = "SampleTimeFine";
  out.series.time_column_number = time_col + 1;
  const std::size_t status_col = find_column(names, "Status");
  std::size_t needed = time_col;
  for (int k = 0; k < 3; ++k) {
    needed = std::max({needed, acc[k], gyr[k], out.series.has_mag ? mag[k] : 0});
  }
  ++needed;

  uint64_t epoch_us = 0;
  uint64_t previous_raw = 0;
  uint64_t previous_line = 0;
  uint64_t clipped_rows = 0, first_clipped_line = 0;
  while (lines->next(line)) {
    const uint64_t n = lines->line_number();
    std::vector<std::string> fields = split_fields(line, delimiter);
    bool blank = true;
    for (const std::string& f : fields) blank = blank && f.empty();
    if (blank) continue;
    // A cut last line (no newline: the export was interrupted) is left out with a warning.
    auto fail_cell = [&](std::size_t col, const std::string& what) {
      if (!lines->last_terminated()) {
        out.last_line_cut = true;
        warnings.push_back(at_line(path, n) + "the last line is cut mid-row (no line end): left out");
        return true;
      }
      error = cell_where(path, n, col, col < names.size() ? names[col] : std::string("?"));
      error += what;
      return false;
    };
    if (fields.size() < needed) {
      std::string what = "truncated line: expected at least ";
      what += std::to_string(needed);
      what += " fields, got ";
      what += std::to_string(fields.size());
      if (fail_cell(fields.size(), what)) break;
      return false;
    }
    uint64_t raw = 0;
    if (!parse_u64(fields[time_col], raw) || raw >= kSampleTimeFineRange_us) {
      std::string what = "not a SampleTimeFine (an unsigned 32-bit count of microseconds): \"";
      what += fields[time_col];
      what += '"';
      if (fail_cell(time_col, what)) break;
      return false;
    }
    if (!out.series.samples.empty()) {
      bool wrapped = false;
      if (!unwrap_sample_time_fine(previous_raw, raw, epoch_us, wrapped)) {
        std::string what = raw == previous_raw ? "repeated time: " : "time goes backwards: ";
        what += fields[time_col];
        what += " after ";
        what += std::to_string(previous_raw);
        what += " (line ";
        what += std::to_string(previous_line);
        what += ")";
        if (raw == previous_raw) what += "; a sample exported twice?";
        if (fail_cell(time_col, what)) break;
        return false;
      }
      if (wrapped && !out.wraps++) out.first_wrap_line = n;
    } else {
      out.first_sample_time_fine_us = raw;
    }
    SeriesSample s;
    s.line = n;
    // From the file's first sample: small times keep whole microseconds exact in the output.
    s.t_s = static_cast<double>(epoch_us + raw - out.first_sample_time_fine_us) * 1e-6;
    bool cut = false;
    auto value = [&](std::size_t col, double& v) {
      const std::optional<double> x = parse_number(fields[col]);
      if (x) {
        v = *x;
        return true;
      }
      std::string what = "not a finite number: \"";
      what += fields[col];
      what += '"';
      cut = fail_cell(col, what);
      return false;
    };
    bool bad_value = false;
    for (int k = 0; k < 3 && !bad_value; ++k) {
      double a = 0.0, g = 0.0, m = 0.0;
      bad_value = !value(acc[k], a) || !value(gyr[k], g) || (out.series.has_mag && !value(mag[k], m));
      s.acc_m_s2[k] = a;
      s.gyr_rad_s[k] = g * kRadPerDeg;
      s.mag[k] = m;
    }
    if (bad_value) {
      if (cut) break;
      return false;
    }
    if (status_col != kNone && status_col < fields.size()) {
      const std::optional<double> status = parse_number(fields[status_col]);
      if (status && *status >= 0 && (static_cast<unsigned>(*status) & kStatusClipAccGyr)) {
        if (!clipped_rows++) first_clipped_line = n;
      }
    }
    out.series.samples.push_back(s);
    previous_raw = raw;
    previous_line = n;
  }
  if (!lines->error().empty()) {
    error = lines->error();
    return false;
  }
  if (out.series.samples.empty()) {
    error = at_line(path, header_line);
    error += "no data rows after the column row";
    return false;
  }
  if (clipped_rows) {
    warnings.push_back(path + ": " + std::to_string(clipped_rows) +
                       " rows with the accelerometer or gyro out of range (Status clipping flags), the first at line " +
                       std::to_string(first_clipped_line) + "; converted as they are");
  }
  return true;
}

}  // namespace elbowcal::convert

namespace elbowcal::convert {

int64_t put_on_clock_of(const DotFile& reference, DotFile& other) {
  const auto range = static_cast<int64_t>(kSampleTimeFineRange_us);
  int64_t offset_us =
      static_cast<int64_t>(other.first_sample_time_fine_us) - static_cast<int64_t>(reference.first_sample_time_fine_us);
  // One clock: the starts are minutes apart, not a wrap period (71.6 min) or more.
  if (offset_us > range / 2) offset_us -= range;
  if (offset_us < -range / 2) offset_us += range;
  const double offset_s = static_cast<double>(offset_us) * 1e-6;
  for (SeriesSample& s : other.series.samples) s.t_s += offset_s;
  return offset_us;
}

}  // namespace elbowcal::convert
