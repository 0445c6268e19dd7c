// BROAD trials (Laidig, Caruso, Cereatti, Seel, Data 6(7), 2021; CC-BY-4.0) read from their HDF5 files.
// Host tools only: uses Debian's libhdf5 C API.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "elbowcal/types.hpp"

namespace elbowcal::broad {

/// One trial, all arrays of equal length.
struct Trial {
  std::string path;                 ///< file it was read from
  std::string name;                 ///< file name without directory and extension
  double sampling_rate_hz = 0.0;    ///< attribute `sampling_rate` [Hz]
  std::vector<Vec3> gyr_rad_s;      ///< `imu_gyr` [rad/s]
  std::vector<Vec3> acc_m_s2;       ///< `imu_acc` [m/s^2]
  std::vector<Vec3> mag_uT;         ///< `imu_mag` [uT]
  std::vector<Quat> opt_quat;       ///< `opt_quat`, sensor -> ENU; NaN where the markers were lost
  std::vector<uint8_t> movement;    ///< `movement`: 1 for the samples that count for the error
  std::size_t size() const { return gyr_rad_s.size(); }
};

/// Reads a trial. On failure returns false and sets `error` to a message naming the file and the
/// dataset (missing, wrong shape, wrong type, unreadable). Never throws for bad files.
bool read_trial(const std::string& path, Trial& trial, std::string& error);

/// Which reference sample stands for a decimated block.
enum class BlockReference : uint8_t {
  mean,  ///< normalised mean of the block's reference quaternions (NaN if any is NaN); movement if all
  last,  ///< the block's last sample (the time the filter state refers to)
};

/// Block mean of `factor` samples (IMU signals averaged; the reference as chosen). A trailing partial
/// block is dropped. factor 1 returns a copy.
Trial decimate(const Trial& trial, int factor, BlockReference reference = BlockReference::mean);

/// The trial files in a folder (`*.hdf5`, `*.h5`), sorted by name. Empty with `error` set if the
/// folder cannot be read.
std::vector<std::string> list_trials(const std::string& folder, std::string& error);

}  // namespace elbowcal::broad
