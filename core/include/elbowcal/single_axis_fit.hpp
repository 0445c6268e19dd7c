// SingleAxisFit: the joint axis when the elbow moves about one axis only (a hinge, or a wearer who
// only bends the elbow, or only turns the forearm). The 2-DoF constraint is then degenerate: with
// w_r along one axis, any second axis fits, and the estimator holds (low_excitation). But one axis
// is determined: w_r = -w1 + R(1<-2) w2 keeps one direction u in IMU1 (and one in IMU2).
//
// Per tick, push() the window's sample (gyros [rad/s], the filters' orientations). The fit keeps
// the sums of the outer products of w_r's three parts in a window of window_s:
//   w_r(delta) = p + cos(delta) q + sin(delta) r   (IMU1 frame),
//   p = -w1 + R1^T (0, 0, w2e_z),  q = R1^T (w2e_x, w2e_y, 0),  r = R1^T (-w2e_y, w2e_x, 0),
// w2e = R2 w2 in IMU2's filter frame, R(1<-2) = R1^T Rz(delta) R2. So the second moment
// M(delta) = sum w_r w_r^T is a quadratic form in (cos, sin) of delta, O(1) to form for any delta.
// The axis u is M's dominant eigenvector (power iteration: no libm trig, bit-identical on every
// platform); the off-axis energy trace(M) - u^T M u is the residual. With delta fixed (9d) delta is
// 0; estimated (6d), delta minimises the residual over a 10 deg grid, refined on a 1 deg grid and
// by a parabola (a hinge's w_r is one-dimensional only in the right relative heading, unless the
// upper arm does not turn, when the angle does not depend on delta either). Only headings whose
// energy trace(M) is within max_energy_ratio of the grid's smallest are candidates: while both
// segments turn together about one axis with the joint still, w_r(delta) is one-dimensional for
// every delta (twice the common rate at delta + pi) and zero only at the right one, so the
// residual alone cannot tell them apart, and a wrong delta would pass the common turn off as joint
// motion (OpenAXES circle-100: the robot turns the whole arm at 37 deg/s before the hinge moves).
//
// Converged: enough motion (RMS along u), a one-dimensional w_r (residual ratio) and an axis that
// stays put, all for converged_hold_s. The angle about u: twist(R R0^T, u) with R and the zero R0
// both taken with the fit's delta (angle_rad()).
//
// Fixed-size state, no heap, no exceptions, no I/O; O(1) per push, the delta search bounded.
#pragma once

#include <array>
#include <cstdint>

#include "elbowcal/types.hpp"

namespace elbowcal {

/// Ring capacity [samples] (5.12 s at 100 Hz, 4.1 s at 125 Hz).
constexpr int kSingleAxisMaxSamples = 512;

struct SingleAxisFitParams {
  double sample_rate_hz = 100.0;  ///< tick rate [Hz], default 100
  bool estimate_heading = false;  ///< fit delta (6d) or take delta = 0 (9d); default false
  /// Window length [s], default 4 (clamped to [16, kSingleAxisMaxSamples] samples).
  double window_s = 4.0;
  /// Samples needed before a fit [s], default 1.
  double min_window_s = 1.0;
  /// RMS of w_r along the axis needed [rad/s], default 0.2 (11 deg/s): a deliberate motion.
  double min_rate_rad_s = 0.2;
  /// RMS off-axis / RMS along the axis at most [1], default 0.2 (the 2-DoF fit's gate).
  double max_residual_ratio = 0.2;
  /// The axis stays within this of where it was when the conditions began to hold [deg],
  /// default 0.5.
  double max_axis_change_deg = 0.5;
  /// Estimated delta: it stays within this of where it was when the conditions began to hold
  /// [deg], default 1 (a delta the motion leaves poorly determined wanders, and the angle with it).
  double max_delta_change_deg = 1.0;
  /// All conditions held for this long [s], default 1.
  double converged_hold_s = 1.0;
  /// Estimated delta: a heading is a candidate only when the mean square of w_r at it is at most
  /// this times the smallest over the grid [1], default 4 (twice the RMS rate). The joint's own
  /// motion is the least relative motion the heading can leave; more is the segments' common turn
  /// mistaken for joint motion.
  double max_energy_ratio = 4.0;
  /// Estimated delta: the full grid search every this long, a local parabola step between [s],
  /// default 0.1 (the search costs ~47 moment evaluations, the step 3).
  double search_interval_s = 0.1;
};

/// Derived once from the parameters.
struct SingleAxisFitCoefficients {
  int window_samples = 400;      ///< [samples]
  int min_samples = 100;         ///< [samples]
  int hold_ticks = 50;           ///< [ticks]
  int search_interval_ticks = 10;  ///< [ticks]
  double max_axis_change_cos = 1.0;  ///< cos(max_axis_change_deg) [1]
  std::array<double, 36> grid_cos{};  ///< cos / sin of the coarse delta grid (10 deg)
  std::array<double, 36> grid_sin{};
  std::array<double, 11> fine_cos{};  ///< cos / sin of -5..5 deg, 1 deg steps
  std::array<double, 11> fine_sin{};
};

/// One sample's parts of w_r in IMU1 [rad/s] (see the header comment).
struct SingleAxisParts {
  Vec3 p = Vec3::Zero();
  Vec3 q = Vec3::Zero();
  Vec3 r = Vec3::Zero();
};

/// The window's sums of outer products: pp, qq, rr, pq, pr, qr (the last three not symmetric).
struct SingleAxisMoments {
  Mat3 pp = Mat3::Zero();
  Mat3 qq = Mat3::Zero();
  Mat3 rr = Mat3::Zero();
  Mat3 pq = Mat3::Zero();
  Mat3 pr = Mat3::Zero();
  Mat3 qr = Mat3::Zero();
};

struct SingleAxisFitState {
  std::array<SingleAxisParts, kSingleAxisMaxSamples> ring{};
  int head = 0;   ///< oldest sample
  int count = 0;  ///< samples in the ring
  SingleAxisMoments sums;
  bool has_fit = false;
  Vec3 axis_upper = Vec3::UnitX();  ///< u, IMU1 frame, sign kept continuous
  double delta_rad = 0.0;           ///< relative heading of the fit [rad]
  double delta_cos = 1.0;           ///< cos and sin of delta_rad (the angle's rotations need no trig)
  double delta_sin = 0.0;
  double rms_rate_rad_s = 0.0;      ///< RMS of w_r along u [rad/s]
  double residual_ratio = 1.0;      ///< RMS off-axis / RMS along u [1]
  double min_energy = 0.0;          ///< estimated delta: smallest trace(M) over the last grid search [rad^2/s^2]
  int good_ticks = 0;               ///< consecutive ticks meeting every condition
  int ticks_since_search = 0;       ///< fit() calls since the last full delta search
  Vec3 streak_axis = Vec3::UnitX(); ///< the axis when the conditions began to hold
  double streak_delta_rad = 0.0;    ///< delta then [rad]
  bool converged = false;
};

class SingleAxisFit {
 public:
  explicit SingleAxisFit(const SingleAxisFitParams& params = {});

  /// One tick: the window's gyros [rad/s] and the filters' orientations (sensor -> filter frame).
  void push(const Vec3& gyr_upper_rad_s, const Vec3& gyr_fore_rad_s, const Quat& q_upper, const Quat& q_fore);
  /// Update the fit on the window: delta (when estimated), the axis, the convergence. Call it on
  /// the ticks that need a fit (the tracker: while the 2-DoF estimator has not converged).
  void fit();
  /// Fit delta (the window's relative heading is the constraint's) or take delta = 0.
  void set_estimate_heading(bool estimate) { params_.estimate_heading = estimate; }
  /// Forget the window and the fit.
  void reset();

  bool has_fit() const { return state_.has_fit; }
  bool converged() const { return state_.converged; }
  /// The axis in IMU1 [unit]; in IMU2 it is R(1<-2)^T of it.
  const Vec3& axis_upper() const { return state_.axis_upper; }
  double delta_rad() const { return state_.delta_rad; }
  double residual_ratio() const { return state_.residual_ratio; }
  double rms_rate_rad_s() const { return state_.rms_rate_rad_s; }

  /// R(1<-2) = R1^T Rz(delta) R2 with the fit's delta.
  Mat3 upper_from_fore(const Quat& q_upper, const Quat& q_fore) const;
  /// The rotation angle about the axis from the zero pose R0 to now R [rad], (-pi, pi], both with
  /// the fit's delta; zero_raw = R1^T R2 at the zero pose, zero_up_upper its vertical in IMU1
  /// (delta turns the zero pose about it). A flexion axis is fixed in IMU1: the twist of R R0^T
  /// about u. A pronation axis is fixed in IMU2: the twist of R0^T R about R^T u (in_fore_frame).
  double angle_rad(const Mat3& upper_from_fore_now, const Mat3& zero_raw_upper_from_fore,
                   const Vec3& zero_up_upper, bool in_fore_frame) const;

  const SingleAxisFitParams& params() const { return params_; }
  const SingleAxisFitCoefficients& coefficients() const { return coeffs_; }
  const SingleAxisFitState& state() const { return state_; }

 private:
  void add(const SingleAxisParts& parts, double sign);
  void recompute_sums();
  Mat3 moment(double cos_delta, double sin_delta) const;
  /// The traces that give trace(M(delta)), the window's sum of |w_r|^2 at a heading [rad^2/s^2].
  struct EnergyTerms {
    double pp, pq, pr, qq, rr, qr;
    double at(double cos_delta, double sin_delta) const;
  };
  EnergyTerms energy_terms() const;
  /// Off-axis energy of M(delta); axis in/out: the power iteration's start and result.
  double residual(double cos_delta, double sin_delta, Vec3& axis) const;
  double search_delta(Vec3& axis, double& min_energy) const;
  double refine_delta(double delta_rad, Vec3& axis) const;

  SingleAxisFitParams params_;
  SingleAxisFitCoefficients coeffs_;
  SingleAxisFitState state_;
};

}  // namespace elbowcal
