// WindowLowPass: a linear-phase FIR low-pass on the axis window's gyro rates, engaged when the
// sensors wobble on their segments; each filtered sample carries the orientations of the filter's
// middle sample (its delay), so that rate and orientation stay paired as the window's model needs.
//
// Why: a sensor on soft tissue (or foam) wobbles on its segment. The wobble is fast (RING's foam
// mounts: 8-12 Hz; the real qmt arm recording too) while joint motion is slower, and it is rotation
// the joint model cannot explain, so it fills the constraint's residual and the fit never converges.
// Low-passing the rates removes it. Not always: the filter delays the window by span_s / 2, and fast
// joint motion (above ~3 Hz) loses its exact pairing with R(1<-2) through it (the simulator at 2.5x
// speed never converges with it). So it engages only once the gyro power above the cutoff is more
// than `engage_share` of all (over moving samples, averaged over `share_time_s`): rigid mounts stay
// at ~0.01-2 %, foam and skin at 10-22 % (docs/axis-estimator.md, "Soft tissue"). It stays engaged.
// Only the window is filtered; the orientation filters, the zero pose and the angles use the raw
// samples.
//
// Taps: a Hann-windowed sinc with cutoff `cutoff_hz` over `span_s` at the window's own rate, unit
// DC gain, exactly symmetric, computed once at construction with portable_math (the same bits on
// every target). cutoff_hz <= 0: never engaged, every sample passes on unchanged.
//
// Fixed size, no heap, no exceptions; O(taps) per sample.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "elbowcal/portable_math.hpp"
#include "elbowcal/relative_heading.hpp"
#include "elbowcal/types.hpp"

namespace elbowcal {

/// Capacity in taps: 0.5 s at a window rate under 200 Hz needs 101.
constexpr int kWindowLowPassMaxTaps = 101;

struct WindowLowPassParams {
  double window_rate_hz = 100.0;  ///< rate of the samples given to add(), after any decimation [Hz]
  double cutoff_hz = 5.5;         ///< -6 dB point [Hz], default 5.5; <= 0: off for good
  double span_s = 0.5;            ///< length of the taps [s], default 0.5 (the delay is half)
  /// Engage when the rates' power above the cutoff exceeds this share of their power [1], default
  /// 0.05; <= 0: engaged from the first sample.
  double engage_share = 0.05;
  /// Time constant of the averaged powers [s], default 4; the decision needs half of it of motion.
  double share_time_s = 4.0;
  /// A sample counts as moving when |w1|^2 + |w2|^2 exceeds this [rad^2/s^2], default 0.09.
  double moving_rate2_rad2_s2 = 0.09;
};

class WindowLowPass {
 public:
  WindowLowPass() = default;
  explicit WindowLowPass(const WindowLowPassParams& p);

  /// Adds one window sample; true when a sample for the window is out, in `out`. Not engaged: the
  /// sample itself. Engaged: the rates filtered and the orientations of the sample taps / 2 back
  /// (none until the filter is full, and none for samples already given out before it engaged).
  bool add(const WindowSample& sample, WindowSample& out);
  /// Forgets the history (the stream was interrupted, or its source changed); the decision stays.
  void restart() { count_ = 0; }
  /// Takes `other`'s history (its samples), keeping this one's engagement and measured powers.
  void take_history_from(const WindowLowPass& other);

  /// Engages it now (the tracker keeps its two windows' filters in step).
  void engage() { engaged_ = taps_ > 1; }
  bool engaged() const { return engaged_; }
  /// The rates' power above the cutoff over all of it, averaged over moving samples [1].
  double high_frequency_share() const { return power_all_ > 0.0 ? power_high_ / power_all_ : 0.0; }
  /// The wobble is measured here and enough moving samples have been (the share means something).
  bool share_decided() const { return measures_ && moving_samples_ >= moving_needed_; }
  /// Measured, and below the engage share now: the sensors sit rigidly on their segments.
  bool rigid_mounts() const { return share_decided() && high_frequency_share() <= engage_share_; }
  int taps() const { return taps_; }
  /// Tap n of taps() (unit sum, symmetric) [1].
  double coefficient(int n) const { return coefficient_[static_cast<std::size_t>(n)]; }

 private:
  /// The middle sample's rates and their filtered values, both IMUs.
  void measure_wobble(const Vec3& upper, const Vec3& fore, const Vec3& upper_filtered, const Vec3& fore_filtered);

  static constexpr uint64_t kMeasureStride = 4;  ///< the wobble is measured on every 4th sample

  int taps_ = 1;
  bool engaged_ = false;
  bool measures_ = false;              ///< decides by itself (engage_share finite and > 0)
  double engage_share_ = 0.05;
  double power_alpha_ = 0.0;           ///< EMA weight per moving sample [1]
  uint64_t moving_needed_ = 0;         ///< measured moving samples before a decision
  double moving_rate2_ = 0.09;         ///< [rad^2/s^2]
  std::array<double, kWindowLowPassMaxTaps> coefficient_{};
  // History: slot head_ holds the newest of count_ samples; index_ counts every sample added. The
  // rates are kept twice (slots k and k + taps_), so the last taps_ of them are always contiguous:
  // rates_[head_ + 1 .. head_ + taps_], oldest first, six values each (IMU1 xyz, IMU2 xyz).
  std::array<std::array<double, 6>, 2 * kWindowLowPassMaxTaps> rates_{};
  std::array<Quat, kWindowLowPassMaxTaps> q_upper_{};
  std::array<Quat, kWindowLowPassMaxTaps> q_fore_{};
  int head_ = 0;
  int count_ = 0;
  uint64_t index_ = 0;
  uint64_t last_unfiltered_index_ = 0;  ///< the last sample given out as it was (before engaging)
  bool gave_unfiltered_ = false;
  // The wobble measure: averaged |w - filtered w|^2 and |w|^2 of the middle sample, both IMUs
  // (moving_samples_ counts the measured ones).
  double power_high_ = 0.0;
  double power_all_ = 0.0;
  uint64_t moving_samples_ = 0;
};

inline WindowLowPass::WindowLowPass(const WindowLowPassParams& p) {
  if (!(std::isfinite(p.window_rate_hz) && p.window_rate_hz > 0.0 && std::isfinite(p.cutoff_hz) &&
        p.cutoff_hz > 0.0 && std::isfinite(p.span_s) && p.span_s > 0.0)) {
    return;  // off
  }
  const int span_samples = static_cast<int>(std::lround(p.span_s * p.window_rate_hz));
  taps_ = std::clamp(span_samples / 2 * 2 + 1, 1, kWindowLowPassMaxTaps);
  if (taps_ < 3) {
    taps_ = 1;
    return;
  }
  engage_share_ = p.engage_share;
  engaged_ = !(p.engage_share > 0.0);
  measures_ = p.engage_share > 0.0 && std::isfinite(p.engage_share);
  const double share_time_s = std::isfinite(p.share_time_s) && p.share_time_s > 0.0 ? p.share_time_s : 4.0;
  const double measured_rate_hz = p.window_rate_hz / static_cast<double>(kMeasureStride);
  power_alpha_ = std::clamp(1.0 / (share_time_s * measured_rate_hz), 0.0, 1.0);
  moving_needed_ = static_cast<uint64_t>(std::lround(0.5 * share_time_s * measured_rate_hz));
  moving_rate2_ = p.moving_rate2_rad2_s2;
  const int middle = (taps_ - 1) / 2;
  const double pi = 3.14159265358979323846;
  const double x_per_tap = 2.0 * p.cutoff_hz / p.window_rate_hz;  // sinc argument per tap
  // The first half and the middle, mirrored: exactly symmetric, so exactly linear phase.
  for (int n = 0; n <= middle; ++n) {
    double s = 0.0, c = 1.0;
    portable_sincos(2.0 * pi * (n + 1) / (taps_ + 1), s, c);
    const double hann = 0.5 - 0.5 * c;
    const double x = x_per_tap * (n - middle);
    double sinc = 1.0;
    if (n != middle) {
      portable_sincos(pi * x, s, c);
      sinc = s / (pi * x);
    }
    coefficient_[static_cast<std::size_t>(n)] = hann * sinc;
    coefficient_[static_cast<std::size_t>(taps_ - 1 - n)] = hann * sinc;
  }
  double sum = 0.0;
  for (int n = 0; n < taps_; ++n) sum += coefficient_[static_cast<std::size_t>(n)];
  for (int n = 0; n < taps_; ++n) coefficient_[static_cast<std::size_t>(n)] /= sum;
}

inline bool WindowLowPass::add(const WindowSample& sample, WindowSample& out) {
  if (taps_ == 1) {
    out = sample;
    return true;
  }
  ++index_;
  head_ = (head_ + 1) % taps_;
  const std::array<double, 6> rates = {sample.gyr_upper_rad_s.x(), sample.gyr_upper_rad_s.y(),
                                       sample.gyr_upper_rad_s.z(), sample.gyr_fore_rad_s.x(),
                                       sample.gyr_fore_rad_s.y(),  sample.gyr_fore_rad_s.z()};
  rates_[static_cast<std::size_t>(head_)] = rates;
  rates_[static_cast<std::size_t>(head_ + taps_)] = rates;
  q_upper_[static_cast<std::size_t>(head_)] = sample.q_upper;
  q_fore_[static_cast<std::size_t>(head_)] = sample.q_fore;
  if (count_ < taps_) ++count_;
  // Not engaged, the filter runs only for the wobble measure, on every kMeasureStride-th sample.
  const bool measure = measures_ && index_ % kMeasureStride == 0;
  bool filtered_ready = false;
  if (count_ == taps_ && (engaged_ || measure)) {
    // Symmetric taps: each pair of samples equally far from the middle shares one product. A fixed
    // order of the sums fixes the bits.
    const int middle = (taps_ - 1) / 2;
    const std::array<double, 6>* window = &rates_[static_cast<std::size_t>(head_ + 1)];  // oldest first
    std::array<double, 6> sum{};
    for (int n = 0; n < middle; ++n) {
      const double h = coefficient_[static_cast<std::size_t>(n)];
      const std::array<double, 6>& early = window[n];
      const std::array<double, 6>& late = window[taps_ - 1 - n];
      for (std::size_t c = 0; c < 6; ++c) sum[c] += h * (early[c] + late[c]);
    }
    const std::array<double, 6>& centre = window[middle];
    const double h_middle = coefficient_[static_cast<std::size_t>(middle)];
    for (std::size_t c = 0; c < 6; ++c) sum[c] += h_middle * centre[c];
    const Vec3 upper(sum[0], sum[1], sum[2]);
    const Vec3 fore(sum[3], sum[4], sum[5]);
    const std::size_t middle_slot = static_cast<std::size_t>((head_ + 1 + middle) % taps_);
    if (measure) {
      measure_wobble(Vec3(centre[0], centre[1], centre[2]), Vec3(centre[3], centre[4], centre[5]), upper, fore);
    }
    const uint64_t middle_index = index_ - static_cast<uint64_t>(middle);
    if (engaged_ && (!gave_unfiltered_ || middle_index > last_unfiltered_index_)) {
      out.gyr_upper_rad_s = upper;
      out.gyr_fore_rad_s = fore;
      out.q_upper = q_upper_[middle_slot];
      out.q_fore = q_fore_[middle_slot];
      filtered_ready = true;
    }
  }
  if (engaged_) return filtered_ready;
  out = sample;
  last_unfiltered_index_ = index_;
  gave_unfiltered_ = true;
  return true;
}

inline void WindowLowPass::measure_wobble(const Vec3& upper, const Vec3& fore, const Vec3& upper_filtered,
                                          const Vec3& fore_filtered) {
  const double all = upper.squaredNorm() + fore.squaredNorm();
  if (!(all > moving_rate2_)) return;
  const double high = (upper - upper_filtered).squaredNorm() + (fore - fore_filtered).squaredNorm();
  power_high_ += power_alpha_ * (high - power_high_);
  power_all_ += power_alpha_ * (all - power_all_);
  ++moving_samples_;
  // Latched: a mount does not become rigid again, and switching back and forth would shift the window.
  if (!engaged_ && moving_samples_ >= moving_needed_ && high_frequency_share() > engage_share_) engaged_ = true;
}

inline void WindowLowPass::take_history_from(const WindowLowPass& other) {
  rates_ = other.rates_;
  q_upper_ = other.q_upper_;
  q_fore_ = other.q_fore_;
  head_ = other.head_;
  count_ = other.count_;
  index_ = other.index_;
  last_unfiltered_index_ = other.last_unfiltered_index_;
  gave_unfiltered_ = other.gave_unfiltered_;
}

}  // namespace elbowcal
