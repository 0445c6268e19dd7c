#include "elbowcal/recording/recording_reader.hpp"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <sys/stat.h>
#include <system_error>
#include <unordered_map>
#include <utility>

namespace elbowcal::recording {

namespace {

// Known columns and their slots in RecordingReader's per-row value array.
constexpr std::array<const char*, RecordingReader::kSlotCount> kSlotNames = {
    "t",                                                                         // 0
    "gyr1_x", "gyr1_y", "gyr1_z", "acc1_x", "acc1_y", "acc1_z",                  // 1..6
    "gyr2_x", "gyr2_y", "gyr2_z", "acc2_x", "acc2_y", "acc2_z",                  // 7..12
    "mag1_x", "mag1_y", "mag1_z", "mag2_x", "mag2_y", "mag2_z",                  // 13..18
    "flexion_true_deg", "pronation_true_deg",                                    // 19, 20
    "flexion_axis_true_x", "flexion_axis_true_y", "flexion_axis_true_z",         // 21..23
    "pronation_axis_true_x", "pronation_axis_true_y", "pronation_axis_true_z",  // 24..26
    "rezero",                                                                    // 27
};
constexpr std::size_t kSlotT = 0;
constexpr std::size_t kSlotGyr1 = 1;
constexpr std::size_t kSlotAcc1 = 4;
constexpr std::size_t kSlotGyr2 = 7;
constexpr std::size_t kSlotAcc2 = 10;
constexpr std::size_t kSlotMag1 = 13;
constexpr std::size_t kSlotMag2 = 16;
constexpr std::size_t kSlotFlexionTrue = 19;
constexpr std::size_t kSlotPronationTrue = 20;
constexpr std::size_t kSlotFlexionAxisTrue = 21;
constexpr std::size_t kSlotPronationAxisTrue = 24;
constexpr std::size_t kSlotRezero = 27;
constexpr std::size_t kRequiredSlots = 13;  // t and the 12 gyr/acc fields
// Slots whose nan/inf makes the row a skipped sample (sensor data and time); truth slots only
// make that row's truth absent.
constexpr std::size_t kSensorSlotsEnd = 19;

// A field shown in a message: at most 40 bytes, control and non-ASCII bytes escaped, so the
// message stays one printable line whatever the input holds.
std::string quote_field(std::string_view text) {
  constexpr std::size_t kMaxShown = 40;
  std::string out = "\"";
  const std::size_t shown = std::min(text.size(), kMaxShown);
  for (std::size_t i = 0; i < shown; ++i) {
    const auto c = static_cast<unsigned char>(text[i]);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += static_cast<char>(c);
    } else if (c < 0x20 || c >= 0x7f) {
      static constexpr char kHex[] = "0123456789abcdef";
      out += "\\x";
      out += kHex[c >> 4];
      out += kHex[c & 0xf];
    } else {
      out += static_cast<char>(c);
    }
  }
  out += '"';
  if (text.size() > kMaxShown) out += "...";
  return out;
}

bool is_blank(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

std::string_view trim(std::string_view s) {
  std::size_t b = 0;
  std::size_t e = s.size();
  while (b < e && is_blank(s[b])) ++b;
  while (e > b && is_blank(s[e - 1])) --e;
  return s.substr(b, e - b);
}

enum class NumberStatus : uint8_t { ok, empty, not_a_number, out_of_range };

// Locale-independent: std::from_chars. Accepts what from_chars accepts ("1.5", "-2e-3", "nan",
// "inf") plus one leading '+'. The whole field must be the number.
NumberStatus parse_number(std::string_view text, double& value) {
  if (text.empty()) return NumberStatus::empty;
  if (text.front() == '+') {
    text.remove_prefix(1);
    if (text.empty() || text.front() == '-' || text.front() == '+') return NumberStatus::not_a_number;
  }
  const char* first = text.data();
  const char* last = text.data() + text.size();
  double parsed = 0.0;
  const auto result = std::from_chars(first, last, parsed, std::chars_format::general);
  if (result.ec == std::errc::result_out_of_range) return NumberStatus::out_of_range;
  if (result.ec != std::errc() || result.ptr != last) return NumberStatus::not_a_number;
  value = parsed;
  return NumberStatus::ok;
}

std::string to_display(std::size_t n) { return std::to_string(n); }

}  // namespace

// ---------------------------------------------------------------------------------------------
// Line sources

LineStatus MemoryLineSource::next_line(std::string& line) {
  line.clear();
  if (failed_ || pos_ >= data_.size()) return LineStatus::end;
  const std::size_t newline = data_.find('\n', pos_);
  const std::size_t stop = newline == std::string_view::npos ? data_.size() : newline;
  if (stop - pos_ > kMaxLineBytes) {
    failed_ = true;
    line.assign(data_.data() + pos_, kMaxLineBytes);  // the start, for the reader's CR check
    return LineStatus::too_long;
  }
  terminated_ = newline != std::string_view::npos;
  line.assign(data_.data() + pos_, stop - pos_);
  pos_ = newline == std::string_view::npos ? data_.size() : newline + 1;
  return LineStatus::ok;
}

FileLineSource::FileLineSource(std::FILE* file) : file_(file), buffer_(kMaxLineBytes) {}

bool FileLineSource::refill() {
  if (at_eof_ || failed_) return false;
  begin_ = 0;
  end_ = std::fread(buffer_.data(), 1, buffer_.size(), file_);
  if (end_ == 0) {
    if (std::ferror(file_)) {
      failed_ = true;
    } else {
      at_eof_ = true;
    }
    return false;
  }
  return true;
}

LineStatus FileLineSource::next_line(std::string& line) {
  line.clear();
  if (failed_) return LineStatus::io_error;
  bool got_bytes = false;
  for (;;) {
    if (begin_ == end_ && !refill()) {
      if (failed_) return LineStatus::io_error;
      terminated_ = false;
      return got_bytes ? LineStatus::ok : LineStatus::end;  // a last line without '\n'
    }
    got_bytes = true;
    const char* start = buffer_.data() + begin_;
    const auto* newline = static_cast<const char*>(std::memchr(start, '\n', end_ - begin_));
    const std::size_t take = newline ? static_cast<std::size_t>(newline - start) : end_ - begin_;
    if (line.size() + take > kMaxLineBytes) {
      failed_ = true;
      return LineStatus::too_long;
    }
    line.append(start, take);
    if (newline) {
      begin_ += take + 1;
      terminated_ = true;
      return LineStatus::ok;
    }
    begin_ = end_;
  }
}

// ---------------------------------------------------------------------------------------------
// RecordingReader

RecordingReader::RecordingReader(std::unique_ptr<LineSource> source, std::string display_name)
    : source_(std::move(source)), name_(std::move(display_name)) {
  slot_column_.fill(-1);
}

RecordingReader::~RecordingReader() {
  source_.reset();
  if (owned_file_) std::fclose(owned_file_);
}

std::unique_ptr<RecordingReader> RecordingReader::open(const std::string& path, std::string& error) {
  if (path == "-") {
    return std::make_unique<RecordingReader>(std::make_unique<FileLineSource>(stdin), "<stdin>");
  }
  std::FILE* file = std::fopen(path.c_str(), "rb");
  if (!file) {
    error = path + ": cannot open: " + std::strerror(errno);
    return nullptr;
  }
  struct stat info {};
  if (::fstat(::fileno(file), &info) == 0 && S_ISDIR(info.st_mode)) {
    std::fclose(file);
    error = path + ": is a directory, not a recording file (give a .csv file inside it)";
    return nullptr;
  }
  auto reader = std::make_unique<RecordingReader>(std::make_unique<FileLineSource>(file), path);
  reader->owned_file_ = file;
  return reader;
}

std::unique_ptr<RecordingReader> RecordingReader::from_memory(std::string_view data,
                                                              std::string display_name) {
  return std::make_unique<RecordingReader>(std::make_unique<MemoryLineSource>(data),
                                           std::move(display_name));
}

ReadStatus RecordingReader::fail(std::string message) {
  error_ = std::move(message);
  state_ = State::failed;
  return ReadStatus::error;
}

// A row that does not parse. On the file's last line without a line end it is a row cut mid-way
// (a crash log): the rows before it stand, reading ends, and truncation() says so.
ReadStatus RecordingReader::fail_row(std::string message) {
  if (source_->last_line_terminated()) return fail(std::move(message));
  truncation_ = std::move(message);
  truncation_ += "; the last line has no line end: cut mid-row (a crash log?), ignored";
  state_ = State::done;
  return ReadStatus::end;
}

namespace {
// A '\r' before the line's end: the file's lines end in CR alone (classic Mac OS, some exporters).
bool has_inner_cr(const std::string& line) {
  const std::size_t cr = line.find('\r');
  return cr != std::string::npos && cr + 1 < line.size();
}
}  // namespace

std::string RecordingReader::where(std::size_t column_index) const {
  std::string s = name_ + ":" + std::to_string(line_) + ":" + to_display(column_index + 1);
  if (column_index < column_names_.size()) s += " (" + column_names_[column_index] + ")";
  return s;
}

// Next line that is neither blank nor a '#' comment. ReadStatus::row = got one.
ReadStatus RecordingReader::next_content_line(std::string_view& content) {
  for (;;) {
    const LineStatus status = source_->next_line(line_buffer_);
    if (status == LineStatus::end) return ReadStatus::end;
    ++line_;
    if (status != LineStatus::io_error && has_inner_cr(line_buffer_)) {
      return fail(name_ + ":" + std::to_string(line_) +
                  ": line ends are CR only ('\\r' without '\\n', classic Mac OS); convert them to "
                  "'\\n' first, e.g. tr '\\r' '\\n' < IN.csv > OUT.csv");
    }
    if (status == LineStatus::too_long) {
      return fail(name_ + ":" + std::to_string(line_) + ": line longer than " +
                  std::to_string(kMaxLineBytes) + " bytes");
    }
    if (status == LineStatus::io_error) {
      return fail(name_ + ":" + std::to_string(line_) + ": read error");
    }
    std::string_view view = line_buffer_;
    if (line_ == 1 && view.substr(0, 3) == "\xEF\xBB\xBF") view.remove_prefix(3);  // UTF-8 BOM
    view = trim(view);
    if (view.empty()) continue;
    if (view.front() == '#') {
      // Remember a commented-out header (numpy.savetxt writes "# t,gyr1_x,...") for the error hint.
      if (state_ == State::need_header && commented_header_line_ == 0 &&
          view.find("gyr1_x") != std::string_view::npos) {
        commented_header_line_ = line_;
      }
      if (state_ == State::need_header && header_comments_.size() < kMaxHeaderComments) {
        header_comments_.emplace_back(trim(view.substr(1)));
      }
      continue;
    }
    content = view;
    return ReadStatus::row;
  }
}

std::string RecordingReader::commented_header_hint() const {
  if (commented_header_line_ == 0) return {};
  return "; line " + std::to_string(commented_header_line_) +
         " looks like a header commented out with '#'";
}

ReadStatus RecordingReader::read_header() {
  if (state_ == State::failed) return ReadStatus::error;
  if (state_ != State::need_header) return ReadStatus::row;
  std::string_view content;
  const ReadStatus status = next_content_line(content);
  if (status == ReadStatus::error) return status;
  if (status == ReadStatus::end) {
    if (line_ == 0) return fail(name_ + ":1: empty file");
    return fail(name_ + ":" + std::to_string(line_) +
                ": no header row (only blank or comment lines)" + commented_header_hint());
  }
  return parse_header(content);
}

ReadStatus RecordingReader::parse_header(std::string_view content) {
  layout_.header_line = line_;
  std::size_t start = 0;
  for (;;) {
    const std::size_t comma = content.find(',', start);
    const std::size_t stop = comma == std::string_view::npos ? content.size() : comma;
    column_names_.emplace_back(trim(content.substr(start, stop - start)));
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  layout_.column_count = column_names_.size();
  column_slot_.assign(column_names_.size(), -1);

  // Duplicates via a hash set: a 64 KiB header can have 32 768 names, too many for a pairwise check.
  std::unordered_map<std::string_view, std::size_t> first_column_of;
  first_column_of.reserve(column_names_.size());
  for (std::size_t c = 0; c < column_names_.size(); ++c) {
    const std::string& name = column_names_[c];
    if (name.empty()) continue;  // an unnamed column is ignored like an unknown one
    const auto [it, inserted] = first_column_of.emplace(name, c);
    if (!inserted) {
      return fail(where(c) + ": duplicate column (also column " + to_display(it->second + 1) + ")");
    }
    for (std::size_t s = 0; s < kSlotCount; ++s) {
      if (name == kSlotNames[s]) {
        column_slot_[c] = static_cast<int16_t>(s);
        slot_column_[s] = static_cast<int32_t>(c);
      }
    }
  }

  std::string missing;
  std::size_t missing_count = 0;
  for (std::size_t s = 0; s < kRequiredSlots; ++s) {
    if (slot_column_[s] < 0) {
      if (!missing.empty()) missing += ", ";
      missing += kSlotNames[s];
      ++missing_count;
    }
  }
  if (missing_count == kRequiredSlots) {
    return fail(name_ + ":" + std::to_string(line_) +
                ": no header row: none of the required columns (t, gyr1_x, ...) in " +
                quote_field(content) + commented_header_hint());
  }
  if (missing_count > 0) {
    return fail(name_ + ":" + std::to_string(line_) + ": missing required column" +
                (missing_count > 1 ? "s " : " ") + missing);
  }

  // Groups of three: all or none.
  struct Group {
    std::size_t first_slot;
    const char* what;
    bool* present;
  };
  const Group groups[] = {
      {kSlotMag1, "magnetometer columns for IMU1", &layout_.has_mag_upper},
      {kSlotMag2, "magnetometer columns for IMU2", &layout_.has_mag_fore},
      {kSlotFlexionAxisTrue, "true flexion axis columns", &layout_.has_flexion_axis_true},
      {kSlotPronationAxisTrue, "true pronation axis columns", &layout_.has_pronation_axis_true},
  };
  for (const Group& g : groups) {
    int present = 0;
    int32_t first_column = -1;
    std::string absent;
    for (std::size_t k = 0; k < 3; ++k) {
      const int32_t col = slot_column_[g.first_slot + k];
      if (col >= 0) {
        ++present;
        if (first_column < 0) first_column = col;
      } else {
        if (!absent.empty()) absent += ", ";
        absent += kSlotNames[g.first_slot + k];
      }
    }
    if (present != 0 && present != 3) {
      return fail(where(static_cast<std::size_t>(first_column)) + ": incomplete " + g.what +
                  ": missing " + absent + " (give all three or none)");
    }
    *g.present = present == 3;
  }
  layout_.has_flexion_true = slot_column_[kSlotFlexionTrue] >= 0;
  layout_.has_pronation_true = slot_column_[kSlotPronationTrue] >= 0;
  layout_.has_rezero = slot_column_[kSlotRezero] >= 0;
  state_ = State::rows;
  return ReadStatus::row;
}

ReadStatus RecordingReader::next(RecordingRow& row) {
  if (state_ == State::need_header) {
    const ReadStatus status = read_header();
    if (status != ReadStatus::row) return status;
  }
  if (state_ == State::failed) return ReadStatus::error;
  if (state_ == State::done) return ReadStatus::end;
  std::string_view content;
  const ReadStatus status = next_content_line(content);
  if (status == ReadStatus::end) {
    state_ = State::done;
    return ReadStatus::end;
  }
  if (status == ReadStatus::error) return status;
  return parse_row(content, row);
}

ReadStatus RecordingReader::parse_row(std::string_view content, RecordingRow& row) {
  const std::size_t expected = layout_.column_count;
  const std::size_t fields =
      static_cast<std::size_t>(std::count(content.begin(), content.end(), ',')) + 1;
  if (fields < expected) {
    return fail_row(where(fields) + ": truncated line: expected " + to_display(expected) +
                " fields, got " + to_display(fields));
  }
  if (fields > expected) {
    return fail(where(expected) + ": too many fields: expected " + to_display(expected) +
                ", got " + to_display(fields));
  }

  std::array<double, kSlotCount> value{};
  std::array<bool, kSlotCount> finite{};
  std::size_t t_column = 0;
  std::string_view t_text;
  std::size_t start = 0;
  for (std::size_t c = 0; c < expected; ++c) {
    const std::size_t comma = content.find(',', start);
    const std::size_t stop = comma == std::string_view::npos ? content.size() : comma;
    const int16_t slot_signed = column_slot_[c];
    if (slot_signed >= 0) {
      const auto slot = static_cast<std::size_t>(slot_signed);
      const std::string_view text = trim(content.substr(start, stop - start));
      double v = 0.0;
      const NumberStatus ns = parse_number(text, v);
      if (ns == NumberStatus::empty) {
        if (slot < kSensorSlotsEnd) return fail_row(where(c) + ": empty field");
        // An empty truth field: no truth on this row.
      } else if (ns == NumberStatus::not_a_number) {
        return fail_row(where(c) + ": not a number: " + quote_field(text));
      } else if (ns == NumberStatus::out_of_range) {
        return fail(where(c) + ": number out of range: " + quote_field(text));
      } else if (slot == kSlotRezero && v != 0.0 && v != 1.0) {
        return fail(where(c) + ": rezero must be 0 or 1, not " + quote_field(text));
      } else {
        value[slot] = v;
        finite[slot] = std::isfinite(v);
        if (slot == kSlotT) {
          t_column = c;
          t_text = text;
        }
      }
    }
    start = stop + 1;
  }

  if (finite[kSlotT]) {
    if (have_last_t_ && !(value[kSlotT] > last_t_s_)) {
      return fail(where(t_column) + ": time not strictly increasing: " + quote_field(t_text) +
                  " after " + quote_field(last_t_text_) + " (line " +
                  std::to_string(last_t_line_) + ")");
    }
    have_last_t_ = true;
    last_t_s_ = value[kSlotT];
    last_t_line_ = line_;
    last_t_text_.assign(t_text);
  }

  row = RecordingRow{};
  row.line = line_;
  row.t_finite = finite[kSlotT];
  row.sample.t_s = row.t_finite ? value[kSlotT] : 0.0;
  auto vec = [&](std::size_t slot) { return Vec3(value[slot], value[slot + 1], value[slot + 2]); };
  row.sample.upper.gyr_rad_s = vec(kSlotGyr1);
  row.sample.upper.acc_m_s2 = vec(kSlotAcc1);
  row.sample.fore.gyr_rad_s = vec(kSlotGyr2);
  row.sample.fore.acc_m_s2 = vec(kSlotAcc2);
  if (layout_.has_mag_upper) {
    row.sample.upper.mag = vec(kSlotMag1);
    row.sample.upper.has_mag = true;
  }
  if (layout_.has_mag_fore) {
    row.sample.fore.mag = vec(kSlotMag2);
    row.sample.fore.has_mag = true;
  }
  bool sensor_finite = true;
  for (std::size_t s = 0; s < kSensorSlotsEnd; ++s) {
    if (slot_column_[s] >= 0 && !finite[s]) sensor_finite = false;
  }
  row.sample_finite = sensor_finite;
  // Clear non-finite sensor values so a caller that ignores sample_finite still never sees NaN.
  if (!sensor_finite) {
    row.sample.upper = ImuSample{};
    row.sample.fore = ImuSample{};
    row.sample.upper.has_mag = layout_.has_mag_upper;
    row.sample.fore.has_mag = layout_.has_mag_fore;
  }

  row.has_flexion_true = finite[kSlotFlexionTrue];
  row.flexion_true_deg = row.has_flexion_true ? value[kSlotFlexionTrue] : 0.0;
  row.has_pronation_true = finite[kSlotPronationTrue];
  row.pronation_true_deg = row.has_pronation_true ? value[kSlotPronationTrue] : 0.0;
  auto axis_ok = [&](std::size_t slot) {
    if (!(finite[slot] && finite[slot + 1] && finite[slot + 2])) return false;
    const double norm = vec(slot).norm();
    return std::isfinite(norm) && norm > 0.0;
  };
  row.has_flexion_axis_true = axis_ok(kSlotFlexionAxisTrue);
  if (row.has_flexion_axis_true) row.flexion_axis_true_upper = vec(kSlotFlexionAxisTrue);
  row.has_pronation_axis_true = axis_ok(kSlotPronationAxisTrue);
  if (row.has_pronation_axis_true) row.pronation_axis_true_fore = vec(kSlotPronationAxisTrue);
  row.rezero = value[kSlotRezero] == 1.0;

  ++rows_;
  if (!row.sample_finite) {
    ++skipped_rows_;
    if (first_skipped_line_ == 0) first_skipped_line_ = line_;
  }
  return ReadStatus::row;
}

}  // namespace elbowcal::recording
