#include "elbowcal/recording/rom_report.hpp"

#include <cstdio>

#include "elbowcal/recording/json_object.hpp"

namespace elbowcal::recording {

namespace {

void add_angle(JsonObject& j, const char* name, const AngleRange& a) {
  const bool valid = a.rows > 0;
  std::string key(name);
  const auto put = [&](const char* suffix, double v) {
    std::string k(key);
    k += suffix;
    j.number_or_null(k.c_str(), valid, v);
  };
  std::string rows(key);
  rows += "_rows";
  j.integer(rows.c_str(), a.rows);
  put("_min_deg", a.min_deg);
  put("_max_deg", a.max_deg);
  put("_range_deg", a.range_deg);
  put("_p5_deg", a.p5_deg);
  put("_p95_deg", a.p95_deg);
}

std::string angle_line(const char* indent, const char* label, const AngleRange& a) {
  std::string line(indent);
  line += label;
  if (a.rows == 0) {
    line += "no rows with this angle";
    return line;
  }
  char buf[200];
  std::snprintf(buf, sizeof buf,
                "%.1f .. %.1f deg (range %.1f; 5th-95th percentile %.1f .. "
                "%.1f) over %llu rows",
                a.min_deg, a.max_deg, a.range_deg, a.p5_deg, a.p95_deg, static_cast<unsigned long long>(a.rows));
  line += buf;
  return line;
}

}  // namespace

std::string rom_json(const RangeOfMotionSummary& rom) {
  JsonObject j;
  add_angle(j, "flexion", rom.flexion);
  add_angle(j, "pronation", rom.pronation);
  j.number("tracking_s", rom.tracking_s);
  j.number("with_angles_s", rom.with_angles_s);
  j.number("duration_s", rom.duration_s);
  j.integer("flexion_repetitions", rom.flexion_repetitions);
  j.number("repetition_prominence_deg", rom.repetition_prominence_deg);
  return j.done();
}

std::vector<std::string> rom_text_lines(const RangeOfMotionSummary& rom, const char* indent) {
  std::vector<std::string> lines;
  lines.push_back(angle_line(indent, "ROM flexion:      ", rom.flexion));
  lines.push_back(angle_line(indent, "ROM pronation:    ", rom.pronation));
  char buf[200];
  std::snprintf(buf, sizeof buf, "%sROM time:         %.2f s tracking, %.2f s with angles, of %.2f s", indent,
                rom.tracking_s, rom.with_angles_s, rom.duration_s);
  lines.emplace_back(buf);
  std::snprintf(buf, sizeof buf, "%sROM repetitions:  %u flexion (peaks of prominence >= %g deg)", indent,
                static_cast<unsigned>(rom.flexion_repetitions), rom.repetition_prominence_deg);
  lines.emplace_back(buf);
  return lines;
}

}  // namespace elbowcal::recording
