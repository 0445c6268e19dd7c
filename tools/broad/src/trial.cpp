#include "elbowcal/broad/trial.hpp"

// tools/CMakeLists.txt gives the HDF5 include directory to users of elbowcal_broad only (INTERFACE), so
// fall back to Debian's serial HDF5 path when compiling this library itself.
#if __has_include(<hdf5.h>)
#include <hdf5.h>
#else
#include <hdf5/serial/hdf5.h>
#endif

#include <algorithm>
#include <cmath>
#include <filesystem>

namespace elbowcal::broad {
namespace {

/// Closes an HDF5 handle on scope exit.
class Handle {
 public:
  using Closer = herr_t (*)(hid_t);
  Handle(hid_t id, Closer closer) : id_(id), closer_(closer) {}
  ~Handle() {
    if (id_ >= 0) closer_(id_);
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  hid_t get() const { return id_; }
  bool valid() const { return id_ >= 0; }

 private:
  hid_t id_;
  Closer closer_;
};

/// Reads dataset `name` as doubles with shape N x cols (cols == 0: rank-1, N). Enum and integer
/// datasets (h5py stores bool as a 1-byte enum) are read as their integer values.
bool read_matrix(hid_t file, const std::string& path, const char* name, std::size_t cols,
                 std::vector<double>& out, std::size_t& rows, std::string& error) {
  auto fail = [&](const std::string& what) {
    error = path + ": dataset '" + name + "': " + what;
    return false;
  };
  if (H5Lexists(file, name, H5P_DEFAULT) <= 0) return fail("missing");
  Handle ds(H5Dopen2(file, name, H5P_DEFAULT), H5Dclose);
  if (!ds.valid()) return fail("cannot be opened (not a dataset?)");
  Handle space(H5Dget_space(ds.get()), H5Sclose);
  if (!space.valid()) return fail("cannot read its dataspace");
  const int rank = H5Sget_simple_extent_ndims(space.get());
  hsize_t dims[2] = {0, 0};
  const std::size_t want_rank = cols == 0 ? 1 : 2;
  if (rank != static_cast<int>(want_rank)) {
    return fail("wrong shape: rank " + std::to_string(rank) + ", expected " +
                (cols == 0 ? std::string("N") : "N x " + std::to_string(cols)));
  }
  H5Sget_simple_extent_dims(space.get(), dims, nullptr);
  if (cols != 0 && dims[1] != cols) {
    return fail("wrong shape: " + std::to_string(dims[0]) + " x " + std::to_string(dims[1]) + ", expected N x " +
                std::to_string(cols));
  }
  rows = static_cast<std::size_t>(dims[0]);
  const std::size_t n = rows * (cols == 0 ? 1 : cols);
  Handle ftype(H5Dget_type(ds.get()), H5Tclose);
  const H5T_class_t cls = H5Tget_class(ftype.get());
  out.assign(n, 0.0);
  if (n == 0) return true;
  if (cls == H5T_FLOAT || cls == H5T_INTEGER) {
    if (H5Dread(ds.get(), H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()) < 0) return fail("read failed");
    return true;
  }
  if (cls == H5T_ENUM) {
    // Read the raw enum values through their native integer base type.
    Handle base(H5Tget_super(ftype.get()), H5Tclose);
    Handle native(H5Tget_native_type(base.get(), H5T_DIR_ASCEND), H5Tclose);
    const std::size_t size = H5Tget_size(native.get());
    if (size != 1) return fail("enum of unsupported size " + std::to_string(size));
    std::vector<int8_t> raw(n);
    Handle mem(H5Tget_native_type(ftype.get(), H5T_DIR_ASCEND), H5Tclose);
    if (H5Dread(ds.get(), mem.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, raw.data()) < 0) return fail("read failed");
    std::transform(raw.begin(), raw.end(), out.begin(), [](int8_t v) { return static_cast<double>(v); });
    return true;
  }
  return fail("unsupported datatype class " + std::to_string(static_cast<int>(cls)));
}

bool read_vec3(hid_t file, const std::string& path, const char* name, std::vector<Vec3>& out, std::size_t& rows,
               std::string& error) {
  std::vector<double> raw;
  if (!read_matrix(file, path, name, 3, raw, rows, error)) return false;
  out.resize(rows);
  for (std::size_t i = 0; i < rows; ++i) out[i] = Vec3(raw[3 * i], raw[3 * i + 1], raw[3 * i + 2]);
  return true;
}

}  // namespace

bool read_trial(const std::string& path, Trial& trial, std::string& error) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);  // our own messages instead of the HDF5 error stack
  trial = Trial{};
  trial.path = path;
  trial.name = std::filesystem::path(path).stem().string();
  if (!std::filesystem::exists(path)) {
    error = path + ": no such file";
    return false;
  }
  if (H5Fis_hdf5(path.c_str()) <= 0) {
    error = path + ": not an HDF5 file";
    return false;
  }
  Handle file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (!file.valid()) {
    error = path + ": cannot open as HDF5";
    return false;
  }
  // Sampling rate: the root attribute `sampling_rate`.
  if (H5Aexists(file.get(), "sampling_rate") <= 0) {
    error = path + ": attribute 'sampling_rate' missing";
    return false;
  }
  {
    Handle attr(H5Aopen(file.get(), "sampling_rate", H5P_DEFAULT), H5Aclose);
    Handle space(H5Aget_space(attr.get()), H5Sclose);
    if (!attr.valid() || H5Sget_simple_extent_npoints(space.get()) != 1 ||
        H5Aread(attr.get(), H5T_NATIVE_DOUBLE, &trial.sampling_rate_hz) < 0) {
      error = path + ": attribute 'sampling_rate': not a readable scalar";
      return false;
    }
    if (!(trial.sampling_rate_hz > 0.0) || !std::isfinite(trial.sampling_rate_hz)) {
      error = path + ": attribute 'sampling_rate': invalid value " + std::to_string(trial.sampling_rate_hz);
      return false;
    }
  }
  std::size_t n_gyr = 0, n_acc = 0, n_mag = 0, n_quat = 0, n_mov = 0;
  if (!read_vec3(file.get(), path, "imu_gyr", trial.gyr_rad_s, n_gyr, error)) return false;
  if (!read_vec3(file.get(), path, "imu_acc", trial.acc_m_s2, n_acc, error)) return false;
  if (!read_vec3(file.get(), path, "imu_mag", trial.mag_uT, n_mag, error)) return false;
  std::vector<double> raw;
  if (!read_matrix(file.get(), path, "opt_quat", 4, raw, n_quat, error)) return false;
  trial.opt_quat.resize(n_quat);
  for (std::size_t i = 0; i < n_quat; ++i) {
    trial.opt_quat[i] = Quat(raw[4 * i], raw[4 * i + 1], raw[4 * i + 2], raw[4 * i + 3]);
  }
  if (!read_matrix(file.get(), path, "movement", 0, raw, n_mov, error)) return false;
  trial.movement.resize(n_mov);
  for (std::size_t i = 0; i < n_mov; ++i) trial.movement[i] = raw[i] != 0.0 ? 1 : 0;
  const std::pair<const char*, std::size_t> lengths[] = {
      {"imu_acc", n_acc}, {"imu_mag", n_mag}, {"opt_quat", n_quat}, {"movement", n_mov}};
  for (const auto& [name, n] : lengths) {
    if (n != n_gyr) {
      error = path + ": dataset '" + name + "': wrong shape: " + std::to_string(n) + " rows, but 'imu_gyr' has " +
              std::to_string(n_gyr);
      return false;
    }
  }
  return true;
}

Trial decimate(const Trial& trial, int factor, BlockReference reference) {
  if (factor <= 1) return trial;
  Trial out;
  out.path = trial.path;
  out.name = trial.name;
  out.sampling_rate_hz = trial.sampling_rate_hz / factor;
  const std::size_t f = static_cast<std::size_t>(factor);
  const std::size_t blocks = trial.size() / f;
  out.gyr_rad_s.resize(blocks);
  out.acc_m_s2.resize(blocks);
  out.mag_uT.resize(blocks);
  out.opt_quat.resize(blocks);
  out.movement.resize(blocks);
  const double inv = 1.0 / static_cast<double>(factor);
  for (std::size_t b = 0; b < blocks; ++b) {
    Vec3 g = Vec3::Zero(), a = Vec3::Zero(), m = Vec3::Zero();
    Eigen::Vector4d q = Eigen::Vector4d::Zero();
    bool all_moving = true;
    const std::size_t first = b * f;
    const Quat& q0 = trial.opt_quat[first];
    for (std::size_t i = first; i < first + f; ++i) {
      g += trial.gyr_rad_s[i];
      a += trial.acc_m_s2[i];
      m += trial.mag_uT[i];
      const Quat& qi = trial.opt_quat[i];
      const double sign = q0.dot(qi) < 0.0 ? -1.0 : 1.0;  // same hemisphere before averaging
      q += sign * Eigen::Vector4d(qi.w(), qi.x(), qi.y(), qi.z());
      all_moving = all_moving && trial.movement[i] != 0;
    }
    out.gyr_rad_s[b] = g * inv;
    out.acc_m_s2[b] = a * inv;
    out.mag_uT[b] = m * inv;
    if (reference == BlockReference::last) {
      out.opt_quat[b] = trial.opt_quat[first + f - 1];
      out.movement[b] = trial.movement[first + f - 1];
    } else {
      const double n = q.norm();
      out.opt_quat[b] = (std::isfinite(n) && n > 0.0) ? Quat(q[0] / n, q[1] / n, q[2] / n, q[3] / n)
                                                      : Quat(NAN, NAN, NAN, NAN);
      out.movement[b] = all_moving ? 1 : 0;
    }
  }
  return out;
}

std::vector<std::string> list_trials(const std::string& folder, std::string& error) {
  std::vector<std::string> files;
  std::error_code ec;
  std::filesystem::directory_iterator it(folder, ec);
  if (ec) {
    error = folder + ": cannot read folder: " + ec.message();
    return files;
  }
  for (const auto& entry : it) {
    const auto ext = entry.path().extension().string();
    if (entry.is_regular_file() && (ext == ".hdf5" || ext == ".h5")) files.push_back(entry.path().string());
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) error = folder + ": no *.hdf5 trial files";
  return files;
}

}  // namespace elbowcal::broad
