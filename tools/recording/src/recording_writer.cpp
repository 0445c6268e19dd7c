#include "elbowcal/recording/recording_writer.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cstring>

namespace elbowcal::recording {

namespace {

constexpr std::size_t kBufferBytes = 64 * 1024;
// A row has at most 1 + 6*3 + 2 + 6 = 27 numbers of at most 24 characters each.
constexpr std::size_t kMaxRowBytes = 1024;

// Appends the shortest decimal form that parses back to exactly `value`.
char* put_number(char* out, char* end, double value) {
  const std::to_chars_result r = std::to_chars(out, end, value);
  return r.ec == std::errc() ? r.ptr : out;
}

char* put_vec(char* out, char* end, const Vec3& v) {
  for (int i = 0; i < 3; ++i) {
    *out++ = ',';
    out = put_number(out, end, v[i]);
  }
  return out;
}

std::string errno_text(int err) { return std::strerror(err); }

}  // namespace

std::string recording_header(const RecordingColumns& c) {
  std::string h = "t,gyr1_x,gyr1_y,gyr1_z,acc1_x,acc1_y,acc1_z,gyr2_x,gyr2_y,gyr2_z,acc2_x,acc2_y,acc2_z";
  if (c.mag_upper) h += ",mag1_x,mag1_y,mag1_z";
  if (c.mag_fore) h += ",mag2_x,mag2_y,mag2_z";
  if (c.truth_angles) h += ",flexion_true_deg,pronation_true_deg";
  if (c.truth_axes) {
    h += ",flexion_axis_true_x,flexion_axis_true_y,flexion_axis_true_z";
    h += ",pronation_axis_true_x,pronation_axis_true_y,pronation_axis_true_z";
  }
  if (c.rezero) h += ",rezero";
  return h;
}

RecordingWriter::~RecordingWriter() {
  std::string ignored;
  close(ignored);
}

bool RecordingWriter::fail(const std::string& message, std::string& error) {
  if (sticky_error_.empty()) sticky_error_ = message;
  error = sticky_error_;
  return false;
}

bool RecordingWriter::open(const std::string& path, const RecordingColumns& columns, std::string& error) {
  if (is_open()) {
    error = path_ + ": writer is already open";
    return false;
  }
  sticky_error_.clear();
  rows_ = 0;
  used_ = 0;
  columns_ = columns;
  for (const std::string& line : columns.comments) {
    if (line.find_first_of("\r\n") != std::string::npos) {
      error = (path == "-" ? std::string("<stdout>") : path) + ": a header comment contains a line break";
      return false;
    }
  }
  if (path.empty()) {
    error = "output path is empty";
    return false;
  }
  if (path == "-") {
    fd_ = STDOUT_FILENO;
    owns_fd_ = false;
    path_ = "<stdout>";
  } else {
    // O_EXCL: creation fails if anything exists at `path` (also a dangling symlink), so no recording
    // is ever overwritten, even by a race with another process.
    const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
    if (fd < 0) {
      const int err = errno;
      error = err == EEXIST ? path + ": already exists; refusing to overwrite it"
                            : path + ": cannot create: " + errno_text(err);
      return false;
    }
    fd_ = fd;
    owns_fd_ = true;
    path_ = path;
  }
  buffer_.assign(kBufferBytes, '\0');

  std::string head;
  for (const std::string& line : columns.comments) head += "# " + line + "\n";
  head += recording_header(columns) + "\n";
  if (!append(head.data(), head.size(), error)) return false;
  return true;
}

bool RecordingWriter::append(const char* data, std::size_t size, std::string& error) {
  // Whole rows only reach the file: a row that does not fit drains the buffer first, so a kill
  // (even SIGKILL) between two write(2)s leaves a file that ends on a row boundary.
  if (size <= buffer_.size() && used_ + size > buffer_.size() && !drain(error)) return false;
  while (size > 0) {
    if (used_ == buffer_.size() && !drain(error)) return false;
    const std::size_t n = std::min(size, buffer_.size() - used_);
    std::memcpy(buffer_.data() + used_, data, n);
    used_ += n;
    data += n;
    size -= n;
  }
  return true;
}

bool RecordingWriter::drain(std::string& error) {
  std::size_t done = 0;
  while (done < used_) {
    const ssize_t n = ::write(fd_, buffer_.data() + done, used_ - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int err = errno;
      used_ = 0;
      return fail(path_ + ": write failed after " + std::to_string(rows_) + " rows: " + errno_text(err), error);
    }
    done += static_cast<std::size_t>(n);
  }
  used_ = 0;
  rows_in_file_ = rows_;  // the buffer holds whole rows only (append)
  return true;
}

bool RecordingWriter::write(const PairedSample& s, const std::optional<TruthAngles>& truth, std::string& error,
                            bool rezero) {
  if (!sticky_error_.empty()) return fail(sticky_error_, error);
  if (!is_open()) {
    error = "recording writer is not open";
    return false;
  }
  const uint64_t row_number = rows_ + 1;
  if ((columns_.mag_upper && !s.upper.has_mag) || (columns_.mag_fore && !s.fore.has_mag)) {
    error = path_ + ": row " + std::to_string(row_number) +
            ": the header has magnetometer columns but the sample has no magnetometer data";
    return false;
  }
  if (columns_.truth_angles && !truth.has_value()) {
    error = path_ + ": row " + std::to_string(row_number) + ": the header has truth columns but the row has no truth";
    return false;
  }

  char row[kMaxRowBytes];
  char* const end = row + sizeof(row);
  char* p = put_number(row, end, s.t_s);
  p = put_vec(p, end, s.upper.gyr_rad_s);
  p = put_vec(p, end, s.upper.acc_m_s2);
  p = put_vec(p, end, s.fore.gyr_rad_s);
  p = put_vec(p, end, s.fore.acc_m_s2);
  if (columns_.mag_upper) p = put_vec(p, end, s.upper.mag);
  if (columns_.mag_fore) p = put_vec(p, end, s.fore.mag);
  if (columns_.truth_angles) {
    *p++ = ',';
    p = put_number(p, end, truth->flexion_deg);
    *p++ = ',';
    p = put_number(p, end, truth->pronation_deg);
  }
  if (columns_.truth_axes) {
    p = put_vec(p, end, columns_.flexion_axis_true);
    p = put_vec(p, end, columns_.pronation_axis_true);
  }
  if (columns_.rezero) {
    *p++ = ',';
    *p++ = rezero ? '1' : '0';
  }
  *p++ = '\n';
  if (!append(row, static_cast<std::size_t>(p - row), error)) return false;
  ++rows_;
  return true;
}

bool RecordingWriter::flush(std::string& error) {
  if (!sticky_error_.empty()) return fail(sticky_error_, error);
  if (!is_open()) return true;
  return drain(error);
}

bool RecordingWriter::sync(std::string& error) {
  if (!flush(error)) return false;
  if (!is_open()) return true;
  if (::fsync(fd_) != 0 && errno != EINVAL && errno != EROFS) {
    // EINVAL/EROFS: stdout on a pipe or terminal cannot be synced; that is not a data loss.
    return fail(path_ + ": fsync failed: " + errno_text(errno), error);
  }
  return true;
}

bool RecordingWriter::close(std::string& error) {
  if (!is_open()) return sticky_error_.empty() ? true : fail(sticky_error_, error);
  bool ok = flush(error);
  if (owns_fd_) {
    if (::close(fd_) != 0 && ok) ok = fail(path_ + ": close failed: " + errno_text(errno), error);
  }
  fd_ = -1;
  owns_fd_ = false;
  buffer_.clear();
  buffer_.shrink_to_fit();
  return ok;
}

}  // namespace elbowcal::recording
