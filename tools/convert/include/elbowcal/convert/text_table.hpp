// Line-by-line reading of a delimited text file (vendor exports, generic CSV) with the positions that
// error messages need: "FILE:LINE:COLUMN (NAME): what". Fields are trimmed of blanks (Movella's SDK
// writes ", " between values) and may be double-quoted ("" inside quotes is one quote).
#pragma once

#include <cstddef>
#include <cstdint>
#include <fstream>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace elbowcal::convert {

/// Splits one line into trimmed fields. A quoted field keeps its delimiters; the quotes go.
std::vector<std::string> split_fields(std::string_view line, char delimiter);

/// Strict number: the whole (trimmed) field must be a finite decimal number ("1e-3", "+2" allowed).
std::optional<double> parse_number(std::string_view field);

class TextLines {
 public:
  /// Opens `path`; on failure nullptr and `error` = "PATH: cannot open: reason".
  static std::unique_ptr<TextLines> open(const std::string& path, std::string& error);

  /// The next line without its terminator ('\r' removed, a UTF-8 byte-order mark dropped on line 1).
  /// False at the end of the file or on a read error (then error() is set).
  bool next(std::string& line);
  uint64_t line_number() const { return line_; }
  /// Whether the last line returned ended with '\n' (false: cut mid-line, as by a crash).
  bool last_terminated() const { return terminated_; }
  /// True when the file has no more lines after the last one returned.
  bool at_end();
  const std::string& error() const { return error_; }
  const std::string& path() const { return path_; }

 private:
  std::ifstream in_;
  std::string path_;
  std::string error_;
  uint64_t line_ = 0;
  bool terminated_ = true;
};

/// "FILE:LINE:COLUMN (NAME): " for a message about one cell (COLUMN 1-based).
std::string cell_where(const std::string& file, uint64_t line, std::size_t column_index,
                       const std::string& column_name);

}  // namespace elbowcal::convert
