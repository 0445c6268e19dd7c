// elbowd --check-mounting: do the magnetometer and the accelerometer turn with the gyro?
//
// A field fixed in the world (gravity, the Earth's magnetic field) seen by a turning sensor obeys
// v(t0) = R(t0<-t1) v(t1), where R(t0<-t1) is the gyro's rotation integrated from t0 to t1 (in board
// axes). For each window of kWindow_s with at least kMinTurn_deg of rotation, the angle between v(t0)
// and R v(t1) is the error; its median over the windows says whether the chip's axes (through its
// mount matrix) agree with the gyro's. For the magnetometer the 24 signed axis permutations are also
// tried and the best is suggested. The accelerometer only counts windows whose ends read |a| = g within 1 m/s^2 (gravity alone).
#pragma once

#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "elbowcal/types.hpp"

namespace elbowcal::firmware {

struct Board;

struct MountSample {
  int64_t t_ns = 0;
  Vec3 gyr_rad_s = Vec3::Zero();  ///< LSM6DSO chip axes
  Vec3 acc_m_s2 = Vec3::Zero();   ///< LSM6DSO chip axes
  Vec3 mag_uT = Vec3::Zero();     ///< LIS3MDL chip axes
  bool has_mag = false;
};

struct VectorAgreement {
  int windows = 0;               ///< windows with enough rotation (and still ends, accelerometer)
  double median_error_deg = 0.0; ///< median angle between v(t0) and R v(t1)
  bool enough = false;           ///< windows >= kMinWindows
  bool agrees = false;           ///< enough and median below the threshold
};

struct MountCheckResult {
  VectorAgreement accel;
  VectorAgreement mag;           ///< with the configured mag_mount
  bool have_mag = false;
  Mat3 best_mag_mount = Mat3::Identity();  ///< the signed axis permutation with the lowest median
  VectorAgreement best_mag;
};

inline constexpr double kMountWindow_s = 1.0;       ///< window length [s]
inline constexpr double kMountWindowStep_s = 0.25;  ///< window start spacing [s]
inline constexpr double kMinTurn_deg = 20.0;        ///< least rotation in a window [deg]
inline constexpr int kMinWindows = 5;               ///< fewer: "not enough rotation" [count]
inline constexpr double kMagAgree_deg = 10.0;       ///< median error below this agrees [deg]
inline constexpr double kAccelAgree_deg = 15.0;     ///< (linear acceleration adds error) [deg]
inline constexpr double kMaxSampleGap_s = 0.03;     ///< a longer gap (lost samples) voids its windows [s]

class MountCheck {
 public:
  MountCheck(const Mat3& imu_mount, const Mat3& mag_mount) : imu_mount_(imu_mount), mag_mount_(mag_mount) {}
  /// Off the tick path (stores every sample).
  void add(const MountSample& s) { samples_.push_back(s); }
  std::size_t size() const { return samples_.size(); }
  MountCheckResult evaluate() const;

 private:
  /// gaps[k]: sample gaps longer than kMaxSampleGap_s before sample k.
  VectorAgreement agreement(const std::vector<Mat3>& orientation, const std::vector<int>& gaps, const std::vector<Vec3>& v,
                            const std::vector<bool>& usable, double threshold_deg) const;
  Mat3 imu_mount_;
  Mat3 mag_mount_;
  std::vector<MountSample> samples_;
};

/// The report lines for one IMU ("upper", "fore") with the configured mount.
std::string format_mount_report(const char* label, const MountCheckResult& r, const Mat3& configured_mag_mount);

/// elbowd --check-mounting: starts the board's chips, reads both IMUs (and magnetometers) for
/// duration_s of board clock time while the wearer turns the board, and writes the instructions and
/// the report to `out`. results (optional, 2 entries) receive upper/fore. Returns the exit code:
/// 0 everything agrees, 1 a disagreement, too little rotation or a chip error.
int run_mount_check(Board& board, double duration_s, std::FILE* out, MountCheckResult* results = nullptr);

}  // namespace elbowcal::firmware
