// RecordingReader: streams the recording CSV (docs/replay.md, "The recording CSV") row by row in
// constant memory. It reads through a small LineSource interface, so the same parser runs on a file,
// on stdin and on an in-memory buffer (the fuzzer). Host-side only: it allocates and does I/O.
//
// Errors are one line, "FILE:LINE:COLUMN (NAME): what", with COLUMN the 1-based column number and NAME
// the header's name for it; errors that concern a whole line are "FILE:LINE: what". A row whose
// sensor data or time is nan/inf is not an error: it is returned with `sample_finite == false` and
// counted, so the caller can skip it (the estimator never sees it) and report it at the end.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "elbowcal/types.hpp"

namespace elbowcal::recording {

/// Longest accepted line in bytes, without its terminator. Longer lines are an error (bounded memory).
constexpr std::size_t kMaxLineBytes = 64 * 1024;

enum class LineStatus : uint8_t {
  ok,        ///< `line` holds the next line, without "\n" (a trailing "\r" is kept; the parser trims it)
  end,       ///< no more lines
  too_long,  ///< the line exceeds kMaxLineBytes; reading stops
  io_error,  ///< the underlying read failed; reading stops
};

/// Source of lines. Lines end at '\n'; a last line without '\n' still counts as a line.
class LineSource {
 public:
  virtual ~LineSource() = default;
  /// Reads the next line into `line` (its previous content is replaced). Never longer than
  /// kMaxLineBytes on `ok`.
  virtual LineStatus next_line(std::string& line) = 0;
  /// Whether the last line returned ended with '\n' (false: the file's last line had none, as a
  /// log cut mid-row by a crash).
  virtual bool last_line_terminated() const { return true; }
};

/// Lines from a memory buffer that outlives the source (the fuzzer, tests).
class MemoryLineSource final : public LineSource {
 public:
  explicit MemoryLineSource(std::string_view data) : data_(data) {}
  LineStatus next_line(std::string& line) override;
  bool last_line_terminated() const override { return terminated_; }

 private:
  std::string_view data_;
  std::size_t pos_ = 0;
  bool failed_ = false;
  bool terminated_ = true;
};

/// Lines from a C stream through a fixed 64 KiB buffer: constant memory however long the file.
class FileLineSource final : public LineSource {
 public:
  /// Does not take ownership of `file`.
  explicit FileLineSource(std::FILE* file);
  LineStatus next_line(std::string& line) override;
  bool last_line_terminated() const override { return terminated_; }

 private:
  bool refill();
  std::FILE* file_;
  std::vector<char> buffer_;
  std::size_t begin_ = 0;  ///< first unread byte in buffer_
  std::size_t end_ = 0;    ///< one past the last valid byte in buffer_
  bool at_eof_ = false;
  bool failed_ = false;
  bool terminated_ = true;
};

/// Which optional column groups the header has.
struct RecordingLayout {
  bool has_mag_upper = false;            ///< mag1_x,mag1_y,mag1_z present
  bool has_mag_fore = false;             ///< mag2_x,mag2_y,mag2_z present
  bool has_flexion_true = false;         ///< flexion_true_deg present
  bool has_pronation_true = false;       ///< pronation_true_deg present
  bool has_flexion_axis_true = false;    ///< flexion_axis_true_x/y/z present (IMU1 frame)
  bool has_pronation_axis_true = false;  ///< pronation_axis_true_x/y/z present (IMU2 frame)
  bool has_rezero = false;               ///< rezero present (elbowd's raw log)
  std::size_t column_count = 0;          ///< fields per row, as in the header
  uint64_t header_line = 0;              ///< 1-based line number of the header
};

/// One data row.
struct RecordingRow {
  uint64_t line = 0;           ///< 1-based line number in the input
  PairedSample sample;         ///< t, IMU1 (upper), IMU2 (fore); has_mag per the layout
  bool t_finite = true;        ///< false: `t` itself was nan/inf (sample.t_s is then 0)
  bool sample_finite = true;   ///< false: t, gyr, acc or mag holds nan/inf; skip this row
  bool has_flexion_true = false;        ///< truth present and finite on this row
  double flexion_true_deg = 0.0;        ///< true flexion [deg]
  bool has_pronation_true = false;      ///< truth present and finite on this row
  double pronation_true_deg = 0.0;      ///< true pronation [deg]
  bool has_flexion_axis_true = false;   ///< truth axis present, finite and non-zero on this row
  Vec3 flexion_axis_true_upper = Vec3::UnitX();   ///< true flexion axis, IMU1 frame (as given)
  bool has_pronation_axis_true = false; ///< truth axis present, finite and non-zero on this row
  Vec3 pronation_axis_true_fore = Vec3::UnitX();  ///< true pronation axis, IMU2 frame (as given)
  /// rezero was 1: a re-zero was requested just before this row's tick (replay it before the tick).
  bool rezero = false;
};

enum class ReadStatus : uint8_t {
  row,    ///< `row` holds the next data row (check row.sample_finite)
  end,    ///< no more rows; the file was good
  error,  ///< error() holds the one-line message; reading stops
};

class RecordingReader {
 public:
  /// `display_name` is used in messages ("rec.csv", "<stdin>").
  RecordingReader(std::unique_ptr<LineSource> source, std::string display_name);
  ~RecordingReader();
  RecordingReader(const RecordingReader&) = delete;
  RecordingReader& operator=(const RecordingReader&) = delete;

  /// Opens `path` ("-" = stdin). On failure returns nullptr and sets `error` to a one-line message.
  static std::unique_ptr<RecordingReader> open(const std::string& path, std::string& error);
  /// Reads from memory (the buffer must outlive the reader).
  static std::unique_ptr<RecordingReader> from_memory(std::string_view data,
                                                      std::string display_name = "<memory>");

  /// Reads the header if not yet done. ReadStatus::row means "header read".
  ReadStatus read_header();
  /// Next data row (reads the header first if needed).
  ReadStatus next(RecordingRow& row);

  const std::string& error() const { return error_; }
  const RecordingLayout& layout() const { return layout_; }
  const std::string& display_name() const { return name_; }
  /// Data rows returned so far (including skipped ones).
  uint64_t rows() const { return rows_; }
  /// Rows returned with sample_finite == false.
  uint64_t skipped_rows() const { return skipped_rows_; }
  /// Line of the first such row (0 if none).
  uint64_t first_skipped_line() const { return first_skipped_line_; }
  /// The last line had no '\n' and did not parse (a log cut mid-row): the rows before it were
  /// returned, then ReadStatus::end. truncation() holds the one-line warning ("FILE:LINE: ...").
  bool last_line_truncated() const { return !truncation_.empty(); }
  const std::string& truncation() const { return truncation_; }
  /// Lines read so far (1-based number of the last line read).
  uint64_t line() const { return line_; }
  /// The '#' comment lines before the header, without the '#' and surrounding blanks (at most
  /// kMaxHeaderComments; elbowd's raw log states its side and heading mode there).
  const std::vector<std::string>& header_comments() const { return header_comments_; }
  static constexpr std::size_t kMaxHeaderComments = 32;

  /// Number of known column slots (t, 12 required IMU fields, 6 mag, 2 truth angles, 6 truth axes,
  /// rezero).
  static constexpr std::size_t kSlotCount = 28;

 private:
  enum class State : uint8_t { need_header, rows, done, failed };
  ReadStatus fail(std::string message);
  ReadStatus fail_row(std::string message);
  ReadStatus next_content_line(std::string_view& content);
  std::string where(std::size_t column_index) const;
  std::string commented_header_hint() const;
  ReadStatus parse_header(std::string_view content);
  ReadStatus parse_row(std::string_view content, RecordingRow& row);

  std::unique_ptr<LineSource> source_;
  std::FILE* owned_file_ = nullptr;  ///< closed in the destructor (not for stdin)
  std::string name_;
  std::string line_buffer_;
  std::string error_;
  std::string truncation_;
  State state_ = State::need_header;
  uint64_t line_ = 0;
  uint64_t commented_header_line_ = 0;  ///< a '#' line before the header that names gyr1_x
  std::vector<std::string> header_comments_;
  uint64_t rows_ = 0;
  uint64_t skipped_rows_ = 0;
  uint64_t first_skipped_line_ = 0;
  RecordingLayout layout_;
  std::vector<std::string> column_names_;   ///< header names, trimmed
  std::vector<int16_t> column_slot_;        ///< per column: slot index, or -1 for an ignored column
  std::array<int32_t, kSlotCount> slot_column_{};  ///< per slot: column index, or -1 if absent
  bool have_last_t_ = false;
  double last_t_s_ = 0.0;
  uint64_t last_t_line_ = 0;
  std::string last_t_text_;
};

}  // namespace elbowcal::recording
