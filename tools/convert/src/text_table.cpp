#include "elbowcal/convert/text_table.hpp"

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>

namespace elbowcal::convert {

namespace {

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

}  // namespace

std::vector<std::string> split_fields(std::string_view line, char delimiter) {
  std::vector<std::string> fields;
  std::string field;
  bool quoted = false;      // inside a quoted part
  bool was_quoted = false;  // the field had quotes: keep its blanks
  for (std::size_t i = 0; i <= line.size(); ++i) {
    if (i == line.size() || (!quoted && line[i] == delimiter)) {
      fields.push_back(was_quoted ? field : std::string(trim(field)));
      field.clear();
      was_quoted = false;
      continue;
    }
    const char c = line[i];
    if (c == '"') {
      if (quoted && i + 1 < line.size() && line[i + 1] == '"') {
        field += '"';
        ++i;
      } else {
        if (!quoted && !was_quoted) field = std::string(trim(field));  // blanks before the quote
        quoted = !quoted;
        was_quoted = true;
      }
      continue;
    }
    if (was_quoted && !quoted && (c == ' ' || c == '\t')) continue;  // blanks after the quote
    field += c;
  }
  return fields;
}

std::optional<double> parse_number(std::string_view field) {
  field = trim(field);
  if (!field.empty() && field.front() == '+') field.remove_prefix(1);
  if (field.empty()) return std::nullopt;
  double v = 0.0;
  const auto r = std::from_chars(field.data(), field.data() + field.size(), v);
  if (r.ec != std::errc() || r.ptr != field.data() + field.size() || !std::isfinite(v)) return std::nullopt;
  return v;
}

std::unique_ptr<TextLines> TextLines::open(const std::string& path, std::string& error) {
  auto lines = std::unique_ptr<TextLines>(new TextLines());
  lines->path_ = path;
  lines->in_.open(path, std::ios::binary);
  if (!lines->in_) {
    error = path;
    error += ": cannot open: ";
    error += std::strerror(errno);
    return nullptr;
  }
  return lines;
}

bool TextLines::next(std::string& line) {
  if (!std::getline(in_, line)) {
    if (in_.bad()) {
      error_ = path_;
      error_ += ": read error";
    }
    return false;
  }
  ++line_;
  terminated_ = !in_.eof();
  if (!line.empty() && line.back() == '\r') line.pop_back();
  if (line_ == 1 && line.rfind("\xEF\xBB\xBF", 0) == 0) line.erase(0, 3);
  return true;
}

bool TextLines::at_end() { return in_.peek() == std::char_traits<char>::eof(); }

std::string cell_where(const std::string& file, uint64_t line, std::size_t column_index,
                       const std::string& column_name) {
  std::string s = file;
  s += ':';
  s += std::to_string(line);
  s += ':';
  s += std::to_string(column_index + 1);
  s += " (";
  s += column_name;
  s += "): ";
  return s;
}

}  // namespace elbowcal::convert
