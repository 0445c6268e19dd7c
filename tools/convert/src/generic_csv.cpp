#include "elbowcal/convert/generic_csv.hpp"

#include <memory>

#include "elbowcal/convert/text_table.hpp"

namespace elbowcal::convert {

namespace {

constexpr std::size_t kNone = static_cast<std::size_t>(-1);

std::string at_line(const std::string& file, uint64_t line) {
  std::string s = file;
  s += ':';
  s += std::to_string(line);
  s += ": ";
  return s;
}

double time_scale(recording::TimeUnit u) {
  return u == recording::TimeUnit::ms ? 1e-3 : u == recording::TimeUnit::us ? 1e-6 : 1.0;
}

}  // namespace

bool parse_column_triple(const std::string& text, std::array<std::string, 3>& out) {
  const std::vector<std::string> parts = split_fields(text, ',');
  if (parts.size() != 3) return false;
  for (std::size_t k = 0; k < 3; ++k) {
    if (parts[k].empty()) return false;
    out[k] = parts[k];
  }
  return true;
}

bool read_generic(const std::string& path, const std::string& time_column, const std::vector<SensorColumns>& sensors,
                  const GenericOptions& options, std::vector<ImuSeries>& out, std::string& error,
                  std::vector<std::string>& warnings) {
  out.assign(sensors.size(), ImuSeries{});
  std::unique_ptr<TextLines> lines = TextLines::open(path, error);
  if (!lines) return false;
  std::string line;
  std::vector<std::string> names;
  uint64_t header_line = 0;
  while (lines->next(line)) {
    if (lines->line_number() <= options.skip_lines) continue;
    std::size_t first = line.find_first_not_of(" \t");
    if (first == std::string::npos || line[first] == '#') continue;
    names = split_fields(line, options.delimiter);
    header_line = lines->line_number();
    break;
  }
  if (!lines->error().empty()) {
    error = lines->error();
    return false;
  }
  if (!header_line) {
    error = path;
    error += ": no header line (the file is empty, or only comments";
    error += options.skip_lines ? " after --skip-lines)" : ")";
    return false;
  }
  auto find = [&](const std::string& name) {
    for (std::size_t i = 0; i < names.size(); ++i) {
      if (names[i] == name) return i;
    }
    return kNone;
  };
  std::string missing;
  auto need = [&](const std::string& name) {
    const std::size_t i = find(name);
    if (i == kNone) {
      if (!missing.empty()) missing += ", ";
      missing += '"';
      missing += name;
      missing += '"';
    }
    return i;
  };
  const std::size_t time_col = need(time_column);
  struct Indices {
    std::array<std::size_t, 3> gyr{}, acc{}, mag{};
  };
  std::vector<Indices> index(sensors.size());
  std::size_t needed = time_col;
  for (std::size_t s = 0; s < sensors.size(); ++s) {
    for (std::size_t k = 0; k < 3; ++k) index[s].gyr[k] = need(sensors[s].gyr[k]);
    for (std::size_t k = 0; k < 3; ++k) index[s].acc[k] = need(sensors[s].acc[k]);
    for (std::size_t k = 0; k < 3; ++k) index[s].mag[k] = sensors[s].has_mag ? need(sensors[s].mag[k]) : 0;
    for (std::size_t k = 0; k < 3; ++k) needed = std::max({needed, index[s].gyr[k], index[s].acc[k], index[s].mag[k]});
  }
  if (!missing.empty()) {
    error = at_line(path, header_line);
    error += "no column ";
    error += missing;
    error += " in the header (it has: ";
    for (std::size_t i = 0; i < names.size() && i < 40; ++i) {
      if (i) error += ", ";
      error += names[i];
    }
    if (names.size() > 40) error += ", ...";
    error += ")";
    if (options.delimiter == ',' && names.size() == 1) error += "; is the delimiter another one (--delimiter)?";
    return false;
  }
  ++needed;
  for (std::size_t s = 0; s < sensors.size(); ++s) {
    out[s].file = path;
    out[s].time_column = time_column;
    out[s].time_column_number = time_col + 1;
    out[s].has_mag = sensors[s].has_mag;
  }
  const double t_scale = time_scale(options.units.time);
  const double gyr_scale = options.units.gyro == recording::GyroUnit::deg_s ? kRadPerDeg : 1.0;
  const double acc_scale = options.units.acc == recording::AccUnit::g ? recording::kStandardGravity_m_s2 : 1.0;
  bool have_previous = false;
  double previous_t = 0.0;
  std::string previous_text;
  uint64_t previous_line = 0;
  std::vector<SeriesSample> row;  // this line's sample of each sensor, kept only when all parse
  while (lines->next(line)) {
    const uint64_t n = lines->line_number();
    const std::size_t first = line.find_first_not_of(" \t");
    if (first == std::string::npos || line[first] == '#') continue;
    const std::vector<std::string> fields = split_fields(line, options.delimiter);
    const bool cut = !lines->last_terminated();
    auto fail = [&](std::size_t col, const std::string& what) {
      if (cut) {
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
      if (fail(fields.size(), what)) break;
      return false;
    }
    bool bad = false;
    bool stop = false;
    auto number = [&](std::size_t col) {
      const std::optional<double> v = parse_number(fields[col]);
      if (v || bad) return v.value_or(0.0);
      bad = true;
      std::string what = fields[col].empty() ? std::string("empty cell") : std::string("not a finite number: \"");
      if (!fields[col].empty()) {
        what += fields[col];
        what += '"';
      }
      stop = fail(col, what);
      return 0.0;
    };
    const double t = number(time_col) * t_scale;
    if (!bad && have_previous && !(t > previous_t)) {
      std::string what = t == previous_t ? "repeated time: \"" : "time goes backwards: \"";
      what += fields[time_col];
      what += "\" after \"";
      what += previous_text;
      what += "\" (line ";
      what += std::to_string(previous_line);
      what += ")";
      bad = true;
      stop = fail(time_col, what);
    }
    row.assign(sensors.size(), SeriesSample{});
    for (std::size_t s = 0; s < sensors.size() && !bad; ++s) {
      row[s].line = n;
      row[s].t_s = t;
      for (std::size_t k = 0; k < 3; ++k) {
        row[s].gyr_rad_s[static_cast<int>(k)] = number(index[s].gyr[k]) * gyr_scale;
        row[s].acc_m_s2[static_cast<int>(k)] = number(index[s].acc[k]) * acc_scale;
        if (sensors[s].has_mag) row[s].mag[static_cast<int>(k)] = number(index[s].mag[k]);
      }
    }
    if (bad) {
      if (stop) break;
      return false;
    }
    for (std::size_t s = 0; s < sensors.size(); ++s) out[s].samples.push_back(row[s]);
    have_previous = true;
    previous_t = t;
    previous_text = fields[time_col];
    previous_line = n;
  }
  if (!lines->error().empty()) {
    error = lines->error();
    return false;
  }
  if (out.empty() || out[0].samples.empty()) {
    error = at_line(path, header_line);
    error += "no data rows after the header";
    return false;
  }
  return true;
}

}  // namespace elbowcal::convert
