// RecordingWriter: writes the recording CSV (docs/recording-format.md) row by row. Used by elbow-sim and
// by the firmware's raw log. It never overwrites: the file is created with O_CREAT | O_EXCL. Numbers
// are written in the shortest form that reads back to the same double (std::to_chars), so a recording
// replays bit-identically. Rows go through a fixed buffer allocated by open(); write() does not
// allocate. Errors are sticky: after one failure every later call fails with the same message.
// One writer belongs to one thread (no locks); the firmware's writer thread owns its raw log.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "elbowcal/types.hpp"

namespace elbowcal::recording {

/// Which optional column groups the file has, its truth axes and its header comments.
struct RecordingColumns {
  bool mag_upper = false;          ///< mag1_x,mag1_y,mag1_z (every row then needs upper.has_mag)
  bool mag_fore = false;           ///< mag2_x,mag2_y,mag2_z (every row then needs fore.has_mag)
  bool truth_angles = false;       ///< flexion_true_deg,pronation_true_deg (every row then needs truth)
  bool truth_axes = false;         ///< flexion_axis_true_x/y/z, pronation_axis_true_x/y/z (constant)
  Vec3 flexion_axis_true = Vec3::UnitZ();    ///< unit flexion axis in IMU1's frame
  Vec3 pronation_axis_true = Vec3::UnitY();  ///< unit pronation axis in IMU2's frame (proximal)
  bool rezero = false;             ///< rezero: 1 on a row whose tick followed a re-zero request
  std::vector<std::string> comments;  ///< each written as "# <line>" before the header; no newlines
};

/// Truth angles of one row [deg].
struct TruthAngles {
  double flexion_deg = 0.0;    ///< flexion from the zero pose [deg]
  double pronation_deg = 0.0;  ///< pronation from the zero pose [deg]
};

/// The header row (without newline) for these columns.
std::string recording_header(const RecordingColumns& columns);

class RecordingWriter {
 public:
  RecordingWriter() = default;
  ~RecordingWriter();
  RecordingWriter(const RecordingWriter&) = delete;
  RecordingWriter& operator=(const RecordingWriter&) = delete;

  /// Creates `path` (fails if it exists: never overwrites) or uses stdout for "-", then writes the
  /// comment lines and the header. On failure returns false and `error` names the path and the reason.
  bool open(const std::string& path, const RecordingColumns& columns, std::string& error);

  /// Writes one row. Fails when a column group in the header has no data in `sample`/`truth`, or when
  /// the output fails (the message names the path and the row). `rezero` goes to the rezero column
  /// (ignored without it).
  bool write(const PairedSample& sample, const std::optional<TruthAngles>& truth, std::string& error,
             bool rezero = false);

  /// Hands every buffered row to the kernel. Call at least once per second for a live log.
  bool flush(std::string& error);
  /// flush() and fsync(): the rows survive a power cut (slow on SD cards; not needed per row).
  bool sync(std::string& error);
  /// Flushes and closes (stdout is flushed, not closed). Safe to call twice.
  bool close(std::string& error);

  bool is_open() const { return fd_ >= 0; }
  uint64_t rows_written() const { return rows_; }
  /// Rows handed to the file by a successful write(2) (rows_written() less those still buffered or
  /// lost to a write failure).
  uint64_t rows_in_file() const { return rows_in_file_; }
  const std::string& path() const { return path_; }

 private:
  bool append(const char* data, std::size_t size, std::string& error);
  bool drain(std::string& error);
  bool fail(const std::string& message, std::string& error);

  int fd_ = -1;
  bool owns_fd_ = false;
  std::string path_;
  RecordingColumns columns_;
  std::vector<char> buffer_;   ///< fixed capacity, allocated by open()
  std::size_t used_ = 0;       ///< bytes in buffer_
  uint64_t rows_ = 0;
  uint64_t rows_in_file_ = 0;  ///< rows_ at the last complete drain
  std::string sticky_error_;   ///< first failure; empty while healthy
};

}  // namespace elbowcal::recording
