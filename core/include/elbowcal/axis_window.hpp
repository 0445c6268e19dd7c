// The joint-axis estimator's window and its statistics: the ring of the last kWindow samples in the
// float layout the passes read, the exact integer excitation moments with the minor rates, the rest
// detection, the per-sample cost the accepted pairs are kept current with, and the information
// rates of the window at an evaluated pair. Fixed-size storage inside the object (about
// 80 * kWindow bytes), nothing allocated.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "elbowcal/axis_estimator_params.hpp"
#include "elbowcal/axis_kernels.hpp"
#include "elbowcal/axis_math.hpp"
#include "elbowcal/types.hpp"

namespace elbowcal {
namespace axis_detail {

/// Quantisation of rates for the exact (integer) excitation sums: 2^-14 rad/s per count.
constexpr double kRateCountsPerRadS = 16384.0;
constexpr double kRateClampRadS = 100.0;  ///< rates are clamped to +-100 rad/s before quantising

/// Eigenvalue-free excitation figure of a 3x3 second-moment matrix S (sum of w w^T over n): sqrt of
/// (sum of the two smaller eigenvalues), approximated without trigonometry as sqrt(c2 / tr),
/// c2 = (tr^2 - |S|_F^2) / 2 the second invariant [rad/s].
double minor_rate_rad_s(const Eigen::Matrix3d& second_moment_per_sample);

/// Information of the window at the last evaluated pair, and the reference the gates compare with
/// once converged (JointAxisEstimatorParams::min_information_rate_rad_s). A rate is the RMS residual
/// one radian of that parameter's error would cause.
struct AxisInformation {
  double flexion_rad_s = 0.0;              ///< flexion axis [rad/s]; default 0
  double pronation_rad_s = 0.0;            ///< pronation axis [rad/s]; default 0
  double heading_rad_s = 0.0;              ///< delta, with the axis prior [rad/s per rad]; default 0
  bool heading_observable = false;         ///< heading_rad_s >= min_heading_information_rad_s
  double reference_flexion_rad_s = 0.0;    ///< flexion rate at convergence, raised, relaxed [rad/s]
  double reference_pronation_rad_s = 0.0;  ///< the same for the pronation axis [rad/s]

  /// Per-sample information (J^T J / n): the inverse block trace is the variance per unit sigma^2.
  /// The axes' rates come from the window alone (gn), delta's from the system with the axis prior
  /// (gn_prior): given well-known axes, delta needs only its own direction to be excited.
  void evaluate(const Mat5& gn, const Mat5& gn_prior, double n, bool prior_active, const JointAxisEstimatorParams& p) {
    const bool heading_estimated = p.heading_mode == AxisHeadingMode::estimated;
    flexion_rad_s = 0.0;
    pronation_rad_s = 0.0;
    heading_rad_s = 0.0;
    Vec5 inv = Vec5::Ones();
    const bool ok = inverse_diagonal(gn, heading_estimated, inv);
    if (ok) {
      const double ta = inv[0] + inv[1];
      const double tb = inv[2] + inv[3];
      if (ta > 0.0) flexion_rad_s = std::sqrt(1.0 / (n * ta));
      if (tb > 0.0) pronation_rad_s = std::sqrt(1.0 / (n * tb));
    }
    if (heading_estimated) {
      // Without an active prior gn_prior is gn: no second factorisation. With it only the last
      // diagonal element of the inverse is needed: for H = L L^T, (H^-1)_44 = 1 / L_44^2.
      double vd = ok ? inv[4] : 0.0;
      if (prior_active) {
        double l[5][5] = {};
        const bool factored = cholesky5(gn_prior, l);
        const double l44 = l[4][4];
        vd = (factored && l44 > 0.0 && std::isfinite(l44)) ? 1.0 / (l44 * l44) : 0.0;
      }
      if (vd > 0.0 && std::isfinite(vd)) heading_rad_s = std::sqrt(1.0 / (n * vd));
    }
    heading_observable = heading_estimated && heading_rad_s >= p.min_heading_information_rad_s;
  }

  /// Both axes' rates above max(min_information_rate_rad_s, information_hold_fraction * reference).
  bool sufficient(const JointAxisEstimatorParams& p) const {
    const double floor_a =
        std::max(p.min_information_rate_rad_s, p.information_hold_fraction * reference_flexion_rad_s);
    const double floor_b =
        std::max(p.min_information_rate_rad_s, p.information_hold_fraction * reference_pronation_rad_s);
    return flexion_rad_s >= floor_a && pronation_rad_s >= floor_b;
  }

  /// Reference: set at convergence, raised by more informative windows, relaxed linearly
  /// (arithmetic only, so bit-identical everywhere).
  void update_reference(bool just_converged, const JointAxisEstimatorParams& p) {
    double& ra = reference_flexion_rad_s;
    double& rb = reference_pronation_rad_s;
    if (just_converged) {
      ra = flexion_rad_s;
      rb = pronation_rad_s;
      return;
    }
    const double relax = 1.0 - 1.0 / static_cast<double>(std::max(p.information_reference_steps, 1));
    ra = std::max(ra * relax, flexion_rad_s);
    rb = std::max(rb * relax, pronation_rad_s);
  }
};

/// State of the window (the samples themselves are in AxisWindow's arrays).
struct AxisWindowState {
  int head = 0;                     ///< slot of the next sample [slot]; default 0
  int count = 0;                    ///< samples held [samples]; default 0
  int still_run = 0;                ///< newest samples all still, capped at kWindow [samples]; 0
  int moving_count = 0;             ///< moving samples held [samples]; default 0
  bool last_push_rejected = false;  ///< the last push() was rejected (bad sample); default false
  uint64_t rejected_samples = 0;    ///< pushes rejected so far [samples]; default 0
  /// Exact integer second moments of the quantised relative rate in each frame (xx xy xz yy yz zz)
  /// [counts^2, 2^-28 rad^2/s^2 each]; default 0.
  std::array<int64_t, 6> moment_upper{};
  std::array<int64_t, 6> moment_fore{};
  double minor_rate_upper_rad_s = 0.0;  ///< excitation figure in IMU1's frame [rad/s]; default 0
  double minor_rate_fore_rad_s = 0.0;   ///< excitation figure in IMU2's frame [rad/s]; default 0
  double mean_square_rate = 0.0;        ///< window mean of |w_r|^2 [rad^2/s^2]; default 0
};

template <int kWindow>
class AxisWindow {
 public:
  static constexpr std::size_t kPadded = (kWindow + kLanes - 1) / kLanes * kLanes;  ///< capacity in vectors

  /// Empty window, storage zeroed.
  void reset() {
    for (auto& column : columns_) column.fill(0.0f);
    rate_counts_upper_.fill({0, 0, 0});
    rate_counts_fore_.fill({0, 0, 0});
    moving_.fill(0);
    state_ = AxisWindowState{};
  }

  const AxisWindowState& state() const { return state_; }
  const SampleColumns<kPadded>& columns() const { return columns_; }
  /// The next sample's slot holds the oldest one (the window is full).
  bool full() const { return state_.count == kWindow; }

  void reject_sample() {
    ++state_.rejected_samples;
    state_.last_push_rejected = true;
  }
  void accept_sample() { state_.last_push_rejected = false; }

  /// Take the sample in slot out of the excitation sums (before it is overwritten).
  void remove_excitation(int slot) {
    accumulate_moments(state_.moment_upper, rate_counts_upper_[slot], -1);
    accumulate_moments(state_.moment_fore, rate_counts_fore_[slot], -1);
    state_.moving_count -= moving_[slot];
  }

  /// Store one sample at the head and advance: orientations r1, r2 (sensor to earth), r = R(1<-2)
  /// with the current heading, gyro rates in each sensor's frame [rad/s]. earth_layout: the
  /// estimated-heading layout (the heading enters per step); else M and R. A sample with
  /// |w_r| >= rest_rate_rad_s counts as moving.
  void store(const Mat3& r1, const Mat3& r2, const Mat3& r, const Vec3& gyr_upper_rad_s, const Vec3& gyr_fore_rad_s,
             bool earth_layout, double rest_rate_rad_s) {
    const Vec3 w_rel_upper = -gyr_upper_rad_s + r * gyr_fore_rad_s;
    const Vec3 w_rel_fore = r.transpose() * w_rel_upper;
    const int slot = state_.head;
    if (earth_layout) {
      // R1, R2, R1 w1, R2 w2.
      const Vec3 w1 = r1 * gyr_upper_rad_s;
      const Vec3 w2 = r2 * gyr_fore_rad_s;
      for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
          columns_[3 * i + j][slot] = static_cast<float>(r1(i, j));
          columns_[9 + 3 * i + j][slot] = static_cast<float>(r2(i, j));
        }
        columns_[18 + i][slot] = static_cast<float>(w1[i]);
        columns_[21 + i][slot] = static_cast<float>(w2[i]);
      }
    } else {
      // M = -[w_r]x R = [w1]x R - R [w2]x, so that N = a^T M b = w_r . (a x R b).
      Mat3 m;
      for (int j = 0; j < 3; ++j) m.col(j) = -w_rel_upper.cross(Vec3(r.col(j)));
      for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
          columns_[3 * i + j][slot] = static_cast<float>(m(i, j));
          columns_[9 + 3 * i + j][slot] = static_cast<float>(r(i, j));
        }
      }
    }
    add_excitation(slot, w_rel_upper, w_rel_fore, rest_rate_rad_s);
    state_.head = (slot + 1) % kWindow;
    if (state_.count < kWindow) ++state_.count;
    if (moving_[slot] != 0) {
      state_.still_run = 0;
    } else if (state_.still_run < kWindow) {
      ++state_.still_run;
    }
  }

  /// Minor rates and mean square rate from the moments (once per step, not per push).
  void update_excitation() {
    const Eigen::Matrix3d su = moment_matrix(state_.moment_upper, state_.count);
    const Eigen::Matrix3d sf = moment_matrix(state_.moment_fore, state_.count);
    state_.minor_rate_upper_rad_s = minor_rate_rad_s(su);
    state_.minor_rate_fore_rad_s = minor_rate_rad_s(sf);
    state_.mean_square_rate = su.trace();
  }

  /// e^2 of one stored sample at (a, b, delta), from the same float values the passes read
  /// [rad^2/s^2]. degenerate_sin_min as in JointAxisEstimatorParams.
  double sample_cost(int slot, const Vec3& a, const Vec3& b, const Eigen::Vector2d& heading, bool earth_layout,
                     double degenerate_sin_min) const {
    const auto col = [&](int c) { return static_cast<double>(columns_[c][slot]); };
    Mat3 m;
    Mat3 r;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) {
        m(i, j) = col(3 * i + j);
        r(i, j) = col(9 + 3 * i + j);
      }
    }
    double num = 0.0;
    double sv = 0.0;
    if (earth_layout) {
      const Mat3 z = rz(heading);
      const Vec3 a_e = m * a;  // m holds R1, r holds R2 here
      const Vec3 b_e = z * (r * b);
      const Vec3 w = z * Vec3(col(21), col(22), col(23)) - Vec3(col(18), col(19), col(20));
      num = w.dot(a_e.cross(b_e));
      sv = a_e.dot(b_e);
    } else {
      num = a.dot(m * b);
      sv = a.dot(r * b);
    }
    const double eps = degenerate_sin_min * degenerate_sin_min;
    return num * num / std::max(1.0 - sv * sv, eps);
  }

  /// J at (a, b, delta) summed sample by sample (for a pair whose cost push() has not kept current).
  double cost(const Vec3& a, const Vec3& b, const Eigen::Vector2d& heading, bool earth_layout,
              double degenerate_sin_min) const {
    double total = 0.0;
    for (int k = 0; k < state_.count; ++k) total += sample_cost(k, a, b, heading, earth_layout, degenerate_sin_min);
    return total;
  }

 private:
  using Rates = std::array<int32_t, 3>;  // quantised rate [2^-14 rad/s]

  void add_excitation(int slot, const Vec3& w_upper, const Vec3& w_fore, double rest_rate_rad_s) {
    rate_counts_upper_[slot] = quantise(w_upper);
    rate_counts_fore_[slot] = quantise(w_fore);
    accumulate_moments(state_.moment_upper, rate_counts_upper_[slot], +1);
    accumulate_moments(state_.moment_fore, rate_counts_fore_[slot], +1);
    moving_[slot] = w_upper.squaredNorm() >= rest_rate_rad_s * rest_rate_rad_s ? 1 : 0;
    state_.moving_count += moving_[slot];
  }

  static Rates quantise(const Vec3& w) {
    Rates q{};
    for (int i = 0; i < 3; ++i) {
      const double c = std::clamp(w[i], -kRateClampRadS, kRateClampRadS);
      q[i] = static_cast<int32_t>(std::lround(c * kRateCountsPerRadS));
    }
    return q;
  }

  static void accumulate_moments(std::array<int64_t, 6>& s, const Rates& q, int64_t sign) {
    const int64_t x = q[0];
    const int64_t y = q[1];
    const int64_t z = q[2];
    s[0] += sign * x * x;
    s[1] += sign * x * y;
    s[2] += sign * x * z;
    s[3] += sign * y * y;
    s[4] += sign * y * z;
    s[5] += sign * z * z;
  }

  static Eigen::Matrix3d moment_matrix(const std::array<int64_t, 6>& s, int count) {
    const double scale = 1.0 / (kRateCountsPerRadS * kRateCountsPerRadS * static_cast<double>(count));
    Eigen::Matrix3d m;
    m << static_cast<double>(s[0]), static_cast<double>(s[1]), static_cast<double>(s[2]),
        static_cast<double>(s[1]), static_cast<double>(s[3]), static_cast<double>(s[4]),
        static_cast<double>(s[2]), static_cast<double>(s[4]), static_cast<double>(s[5]);
    return m * scale;
  }

  AxisWindowState state_;
  alignas(64) SampleColumns<kPadded> columns_{};           // the samples, one float array per entry
  std::array<Rates, kWindow> rate_counts_upper_{};         // quantised w_r in IMU1's frame
  std::array<Rates, kWindow> rate_counts_fore_{};          // quantised w_r in IMU2's frame
  std::array<uint8_t, kWindow> moving_{};                  // 1: |w_r| >= rest_rate_rad_s
};

}  // namespace axis_detail
}  // namespace elbowcal
