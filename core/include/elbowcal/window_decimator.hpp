// WindowDecimator: at high sample rates the axis window takes one sample per group of k ticks, so
// that its M samples span the same seconds as at 100 Hz (docs/axis-estimator.md, "Any sample rate").
//
// A group's sample is the mean of its k gyro rates (each already the rate its filter applied over one
// step) with the mean of its k step-midpoint orientations (sign-aligned, normalised): for a steady
// rotation that is the orientation at the middle of the group's interval, to first order, so the
// rate and the orientation stay paired as the window's model needs. k = 1 passes every sample on
// unchanged (the same bits as without the decimator).
//
// Fixed size, no heap, no exceptions; O(1) per tick.
#pragma once

#include <algorithm>
#include <cmath>

#include "elbowcal/relative_heading.hpp"
#include "elbowcal/types.hpp"

namespace elbowcal {

/// k for a sample rate: floor(rate / window_rate_hz), at least 1 (125 Hz: 1, 200 Hz: 2, 400 Hz: 4).
inline int window_decimation_for(double sample_rate_hz, double window_rate_hz) {
  if (!(std::isfinite(sample_rate_hz) && std::isfinite(window_rate_hz) && window_rate_hz > 0.0)) return 1;
  const double ratio = std::floor(sample_rate_hz / window_rate_hz + 1e-9);
  return static_cast<int>(std::clamp(ratio, 1.0, 64.0));
}

class WindowDecimator {
 public:
  explicit WindowDecimator(int group_ticks = 1) : group_ticks_(std::max(1, group_ticks)) {}

  /// Adds one tick's sample; true when a group is complete, with its sample in `out`.
  bool add(const WindowSample& sample, WindowSample& out) {
    if (group_ticks_ == 1) {
      out = sample;
      return true;
    }
    if (count_ == 0) {
      gyr_upper_sum_ = Vec3::Zero();
      gyr_fore_sum_ = Vec3::Zero();
      q_upper_sum_ = Eigen::Vector4d::Zero();
      q_fore_sum_ = Eigen::Vector4d::Zero();
    }
    gyr_upper_sum_ += sample.gyr_upper_rad_s;
    gyr_fore_sum_ += sample.gyr_fore_rad_s;
    add_aligned(q_upper_sum_, sample.q_upper);
    add_aligned(q_fore_sum_, sample.q_fore);
    if (++count_ < group_ticks_) return false;
    const double inv = 1.0 / static_cast<double>(count_);
    out.gyr_upper_rad_s = gyr_upper_sum_ * inv;
    out.gyr_fore_rad_s = gyr_fore_sum_ * inv;
    out.q_upper = mean_of(q_upper_sum_, sample.q_upper);
    out.q_fore = mean_of(q_fore_sum_, sample.q_fore);
    count_ = 0;
    return true;
  }
  /// Drops a partial group (the stream was interrupted).
  void restart() { count_ = 0; }
  int group_ticks() const { return group_ticks_; }

 private:
  static void add_aligned(Eigen::Vector4d& sum, const Quat& q) {
    const Eigen::Vector4d v(q.w(), q.x(), q.y(), q.z());
    sum += (sum.dot(v) < 0.0) ? Eigen::Vector4d(-v) : v;  // q and -q are the same rotation
  }
  static Quat mean_of(const Eigen::Vector4d& sum, const Quat& fallback) {
    const double n = sum.norm();
    return n > 1e-12 ? Quat(sum(0) / n, sum(1) / n, sum(2) / n, sum(3) / n) : fallback;
  }

  int group_ticks_ = 1;
  int count_ = 0;
  Vec3 gyr_upper_sum_ = Vec3::Zero();
  Vec3 gyr_fore_sum_ = Vec3::Zero();
  Eigen::Vector4d q_upper_sum_ = Eigen::Vector4d::Zero();
  Eigen::Vector4d q_fore_sum_ = Eigen::Vector4d::Zero();
};

}  // namespace elbowcal
