// libFuzzer target: arbitrary bytes into the recording CSV reader (memory source), cross-checked
// against the buffered file source (fmemopen) and fed through the output formatter. Any crash,
// sanitizer report or broken invariant (__builtin_trap) is a finding. Run: fuzz/run.sh [SECONDS].
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <string>
#include <string_view>

#include "elbowcal/recording/output_csv.hpp"
#include "elbowcal/recording/recording_reader.hpp"

namespace {

using namespace elbowcal;
using namespace elbowcal::recording;

void check(bool condition) {
  if (!condition) __builtin_trap();
}

// Both line sources must split the same bytes into the same lines.
void cross_check_line_sources(std::string_view input) {
  if (input.empty()) return;
  std::FILE* file = fmemopen(const_cast<char*>(input.data()), input.size(), "rb");
  if (!file) return;
  MemoryLineSource memory(input);
  FileLineSource buffered(file);
  std::string a;
  std::string b;
  for (;;) {
    const LineStatus sa = memory.next_line(a);
    const LineStatus sb = buffered.next_line(b);
    check(sa == sb);
    if (sa != LineStatus::ok) break;
    check(a == b);
    check(memory.last_line_terminated() == buffered.last_line_terminated());
    check(a.size() <= kMaxLineBytes);
    check(a.find('\n') == std::string::npos);
  }
  std::fclose(file);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  const std::string_view input(reinterpret_cast<const char*>(data), size);
  cross_check_line_sources(input);

  auto reader = RecordingReader::from_memory(input, "fuzz.csv");
  OutputCsvWriter writer(nullptr, OutputFormat::csv);      // format() only; nothing is written
  OutputCsvWriter json(nullptr, OutputFormat::json_lines);
  RecordingRow row;
  bool have_t = false;
  double last_t = 0.0;
  uint64_t last_line = 0;
  uint64_t rows = 0;
  uint64_t skipped = 0;
  for (;;) {
    const ReadStatus status = reader->next(row);
    if (status == ReadStatus::error) {
      const std::string& e = reader->error();
      check(!e.empty());
      check(e.rfind("fuzz.csv:", 0) == 0);
      check(e.find('\n') == std::string::npos);
      // Once failed, the reader stays failed.
      check(reader->next(row) == ReadStatus::error);
      break;
    }
    if (status == ReadStatus::end) {
      check(reader->next(row) == ReadStatus::end);
      break;
    }
    ++rows;
    check(row.line > last_line);
    last_line = row.line;
    // Whatever the input, the sample never carries NaN/Inf, and time strictly increases.
    check(is_finite(row.sample.upper) && is_finite(row.sample.fore) && std::isfinite(row.sample.t_s));
    if (!row.sample_finite) ++skipped;
    if (row.t_finite) {
      check(!have_t || row.sample.t_s > last_t);
      have_t = true;
      last_t = row.sample.t_s;
    }
    check(!row.has_flexion_true || std::isfinite(row.flexion_true_deg));
    check(!row.has_pronation_true || std::isfinite(row.pronation_true_deg));
    check(!row.has_flexion_axis_true || row.flexion_axis_true_upper.allFinite());

    // Push the parsed numbers (anything from the file, huge or tiny) through the formatter.
    OutputRecord record;
    record.tracker.t_s = row.sample.t_s;
    record.tracker.angles_valid = true;
    record.tracker.flexion_deg = row.sample.upper.gyr_rad_s.x();
    record.tracker.pronation_deg = row.sample.fore.gyr_rad_s.y();
    record.tracker.carrying_deg = (rows % 2) ? std::numeric_limits<double>::quiet_NaN()
                                             : -std::numeric_limits<double>::infinity();  // must print empty
    record.tracker.axes_valid = true;
    record.tracker.flexion_axis_upper = row.sample.upper.acc_m_s2;
    record.tracker.pronation_axis_fore = row.sample.fore.acc_m_s2;
    record.tracker.quality = row.pronation_true_deg;
    record.heading_valid = true;
    record.heading_offset_deg = row.sample.upper.mag.x();
    for (OutputCsvWriter* w : {&writer, &json}) {
      const std::string_view line = w->format(record);
      check(!line.empty() && line.back() == '\n');
      check(line.find("nan") == std::string_view::npos);
      check(line.find("inf") == std::string_view::npos);
      check(line.find('\n') == line.size() - 1);
    }
    const std::string_view csv_line = writer.format(record);
    std::size_t commas = 0;
    for (const char c : csv_line) commas += c == ',';
    check(commas == kOutputColumns.size() - 1);
  }
  check(reader->rows() == rows);
  check(reader->skipped_rows() == skipped);
  return 0;
}
