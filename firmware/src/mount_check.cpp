#include "elbowcal/firmware/mount_check.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "elbowcal/firmware/mount.hpp"

namespace elbowcal::firmware {

namespace {

constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;
constexpr double kG_m_s2 = 9.80665;

double angle_deg(const Vec3& a, const Vec3& b) {
  const double c = a.normalized().dot(b.normalized());
  return std::acos(std::clamp(c, -1.0, 1.0)) * kRadToDeg;
}

double rotation_deg(const Mat3& r) {
  return std::acos(std::clamp((r.trace() - 1.0) * 0.5, -1.0, 1.0)) * kRadToDeg;
}

/// Mean of v over [i - 2, i + 2] (the end of a window, smoothed against noise).
Vec3 smoothed(const std::vector<Vec3>& v, std::size_t i) {
  const std::size_t lo = i >= 2 ? i - 2 : 0;
  const std::size_t hi = std::min(v.size() - 1, i + 2);
  Vec3 sum = Vec3::Zero();
  for (std::size_t k = lo; k <= hi; ++k) sum += v[k];
  return sum / static_cast<double>(hi - lo + 1);
}

}  // namespace

VectorAgreement MountCheck::agreement(const std::vector<Mat3>& orientation, const std::vector<int>& gaps,
                                      const std::vector<Vec3>& v,
                                      const std::vector<bool>& usable, double threshold_deg) const {
  VectorAgreement out;
  std::vector<double> errors;
  const int64_t window_ns = static_cast<int64_t>(kMountWindow_s * 1e9);
  const int64_t step_ns = static_cast<int64_t>(kMountWindowStep_s * 1e9);
  std::size_t j = 0;
  int64_t next_start = samples_.empty() ? 0 : samples_.front().t_ns;
  for (std::size_t i = 0; i < samples_.size(); ++i) {
    if (samples_[i].t_ns < next_start) continue;
    next_start = samples_[i].t_ns + step_ns;
    j = std::max(j, i);
    while (j < samples_.size() && samples_[j].t_ns - samples_[i].t_ns < window_ns) ++j;
    if (j >= samples_.size()) break;
    if (!usable[i] || !usable[j]) continue;
    if (gaps[j] != gaps[i]) continue;  // a lost sample inside: the gyro integral is unreliable
    const Mat3 r = orientation[i].transpose() * orientation[j];  // R(t_i <- t_j), board axes
    if (rotation_deg(r) < kMinTurn_deg) continue;
    errors.push_back(angle_deg(smoothed(v, i), r * smoothed(v, j)));
  }
  out.windows = static_cast<int>(errors.size());
  out.enough = out.windows >= kMinWindows;
  if (!errors.empty()) {
    std::nth_element(errors.begin(), errors.begin() + static_cast<std::ptrdiff_t>(errors.size() / 2), errors.end());
    out.median_error_deg = errors[errors.size() / 2];
  }
  out.agrees = out.enough && out.median_error_deg < threshold_deg;
  return out;
}

MountCheckResult MountCheck::evaluate() const {
  MountCheckResult result;
  const std::size_t n = samples_.size();
  if (n < 2) return result;
  // Orientation of the board at each sample relative to the first, from the gyro (board axes).
  std::vector<Mat3> orientation(n, Mat3::Identity());
  std::vector<int> gaps(n, 0);
  for (std::size_t k = 1; k < n; ++k) {
    const double dt = static_cast<double>(samples_[k].t_ns - samples_[k - 1].t_ns) * 1e-9;
    gaps[k] = gaps[k - 1] + (dt > kMaxSampleGap_s ? 1 : 0);
    const Vec3 w = imu_mount_ * samples_[k].gyr_rad_s;
    const double angle = w.norm() * dt;
    const Mat3 step = angle > 0.0 ? Mat3(Eigen::AngleAxisd(angle, w.normalized())) : Mat3::Identity();
    orientation[k] = orientation[k - 1] * step;
  }
  std::vector<Vec3> acc(n), mag_chip(n);
  std::vector<bool> still(n), all(n, true);
  bool have_mag = true;
  for (std::size_t k = 0; k < n; ++k) {
    const MountSample& s = samples_[k];
    acc[k] = imu_mount_ * s.acc_m_s2;
    mag_chip[k] = s.mag_uT;
    have_mag = have_mag && s.has_mag;
    still[k] = std::fabs(acc[k].norm() - kG_m_s2) < 1.0;  // |a| = g: little linear acceleration
  }
  result.accel = agreement(orientation, gaps, acc, still, kAccelAgree_deg);
  result.have_mag = have_mag;
  if (!have_mag) return result;
  auto with_mount = [&](const Mat3& m) {
    std::vector<Vec3> v(n);
    for (std::size_t k = 0; k < n; ++k) v[k] = m * mag_chip[k];
    return agreement(orientation, gaps, v, all, kMagAgree_deg);
  };
  result.mag = with_mount(mag_mount_);
  const Mat3* candidates = signed_axis_rotations();
  bool first = true;
  for (int c = 0; c < kSignedAxisRotationCount; ++c) {
    const VectorAgreement a = with_mount(candidates[c]);
    if (first || a.median_error_deg < result.best_mag.median_error_deg) {
      result.best_mag = a;
      result.best_mag_mount = candidates[c];
      first = false;
    }
  }
  return result;
}

std::string format_mount_report(const char* label, const MountCheckResult& r, const Mat3& configured_mag_mount) {
  char line[512];
  std::string out;
  auto verdict = [](const VectorAgreement& a) {
    return !a.enough ? "NOT ENOUGH ROTATION" : a.agrees ? "agrees" : "DISAGREES";
  };
  std::snprintf(line, sizeof line, "%s: accelerometer vs gyro: %s (median %.1f deg over %d windows with |a| = g at both ends)\n",
                label, verdict(r.accel), r.accel.median_error_deg, r.accel.windows);
  out += line;
  if (!r.have_mag) return out;
  const std::string configured = format_mount(configured_mag_mount);
  std::snprintf(line, sizeof line, "%s: magnetometer vs gyro: %s (median %.1f deg over %d windows) with mag_mount = \"%s\"\n",
                label, verdict(r.mag), r.mag.median_error_deg, r.mag.windows, configured.c_str());
  out += line;
  if (r.mag.enough && !r.mag.agrees && r.best_mag.agrees) {
    const std::string best = format_mount(r.best_mag_mount);
    std::snprintf(line, sizeof line,
                  "%s: best signed axes \"%s\" (median %.1f deg): set imu.%s.mag_mount = \"%s\"\n", label,
                  best.c_str(), r.best_mag.median_error_deg, label, best.c_str());
    out += line;
  }
  return out;
}

}  // namespace elbowcal::firmware
