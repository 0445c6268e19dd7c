// JointAxisEstimator: finds the elbow's flexion axis (fixed in IMU1, upper arm) and pronation axis
// (fixed in IMU2, forearm) from ordinary motion, one optimisation step per 100 Hz tick on a window of
// the last kWindow samples. Derivation, step control and figures: docs/axis-estimator.md.
//
// Cost (Mueller, Schauer, Seel): relative rate in IMU1 coordinates w_r = -w1 + R w2, R = R(1<-2) =
// R1^T R2; for a 2-DoF joint w_r lies in the plane of a and R b, so the residual is its component
// along the plane normal, e = w_r . (a x R b) / |a x R b|, and J(a, b) = sum_k e_k^2.
// With N = a^T M b (M = -[w_r]x R, precomputed at push time) and s = a^T R b the residual is
// e = N / sqrt(1 - s^2); a Gauss-Newton step only needs e^2 = N^2 w, J^T e = w N g and
// J^T J = w g g^T with w = 1 / (1 - s^2) and g = dN + (N s w) ds, so a step takes no square root.
//
// The class composes its parts: the parameters (axis_estimator_params.hpp), the window and its
// statistics (axis_window.hpp), the passes over it (axis_kernels.hpp) and the step policy
// (axis_step_policy.hpp). No heap, no exceptions, no I/O after construction; the window is
// fixed-size storage inside the object (about 80 * kWindow bytes).
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <cstdint>

#include "elbowcal/axis_estimator_params.hpp"
#include "elbowcal/axis_kernels.hpp"
#include "elbowcal/axis_math.hpp"
#include "elbowcal/axis_step_policy.hpp"
#include "elbowcal/portable_math.hpp"
#include "elbowcal/axis_window.hpp"
#include "elbowcal/tracker_types.hpp"
#include "elbowcal/types.hpp"

namespace elbowcal {

/// Result of evaluating the cost and its derivatives at (a, b); tangent coordinates are in the bases
/// returned in flexion_tangent / pronation_tangent (columns), parameters ordered (a1, a2, b1, b2, delta).
struct AxisCostEvaluation {
  double cost = 0.0;                     ///< J = sum e^2 [rad^2/s^2]
  Vec5 gradient = Vec5::Zero();          ///< dJ / d(a1, a2, b1, b2, delta) [rad^2/s^2 / rad]
  Mat5 gauss_newton = Mat5::Zero();      ///< sum J_k^T J_k [rad^2/s^2 / rad^2] (delta row 0 if fixed)
  Eigen::Matrix<double, 3, 2> flexion_tangent = Eigen::Matrix<double, 3, 2>::Zero();
  Eigen::Matrix<double, 3, 2> pronation_tangent = Eigen::Matrix<double, 3, 2>::Zero();
  int samples = 0;             ///< samples in the window
  int degenerate_samples = 0;  ///< samples with |a x R b| < degenerate_sin_min
};

template <int kWindow>
class JointAxisEstimator {
  static_assert(kWindow >= 16, "window too short to estimate 4 parameters");

 public:
  using Params = JointAxisEstimatorParams;
  using StepReport = AxisStepReport;
  static constexpr int kWindowSamples = kWindow;
  static constexpr int kMaxStarts = axis_detail::kMaxStarts;

  explicit JointAxisEstimator(const Params& params = {})
      : policy_(sanitised(params, kWindow, kMaxStarts), kWindow) {
    reset();
  }

  /// Forget the window and the estimate; the next motion starts a new multi-start search.
  void reset() {
    window_.reset();
    policy_.reset();
  }

  /// Keep the window but restart the optimisation from one given pair (no multi-start search).
  void start_from(const Vec3& flexion_axis_guess, const Vec3& pronation_axis_guess, double heading_rad = 0.0) {
    policy_.start_from(flexion_axis_guess, pronation_axis_guess, heading_rad);
  }

  /// Add one sample: gyro rates in each sensor's frame [rad/s], orientations sensor-to-earth.
  /// A non-finite or zero-norm input is rejected (counted) and never enters the window.
  void push(const Vec3& gyr_upper_rad_s, const Vec3& gyr_fore_rad_s, const Quat& q_upper,
            const Quat& q_fore) {
    const double nu = q_upper.squaredNorm();
    const double nf = q_fore.squaredNorm();
    if (!gyr_upper_rad_s.allFinite() || !gyr_fore_rad_s.allFinite() || !q_upper.coeffs().allFinite() ||
        !q_fore.coeffs().allFinite() || !(nu > 0.25 && nu < 4.0) || !(nf > 0.25 && nf < 4.0)) {
      window_.reject_sample();
      return;
    }
    window_.accept_sample();
    const Mat3 r1 = q_upper.normalized().toRotationMatrix();
    const Mat3 r2 = q_fore.normalized().toRotationMatrix();
    const bool heading = policy_.estimating_heading();
    // R(1<-2) with the current heading estimate (fixed mode: delta = 0).
    const Mat3 r = heading ? Mat3(r1.transpose() * axis_detail::rz(policy_.state().heading) * r2)
                           : Mat3(r1.transpose() * r2);
    const int slot = window_.state().head;
    if (window_.full()) {
      window_.remove_excitation(slot);
      track_costs(slot, -1.0);
    }
    window_.store(r1, r2, r, gyr_upper_rad_s, gyr_fore_rad_s, heading, policy_.params().rest_rate_rad_s);
    track_costs(slot, +1.0);
  }

  /// Exactly one optimisation step on the window (or a hold, with the reason).
  StepReport step() {
    StepReport report;
    axis_detail::StepEvaluation ev;
    if (!evaluate_step(ev, report)) return report;
    double moved_rad = 0.0;
    const HoldReason reason = policy_.levenberg_marquardt(ev, report, moved_rad);
    return policy_.finish_step(ev, report, reason, moved_rad);
  }

  /// Heading estimated: an independent source agrees with delta (see AxisStepPolicy).
  void set_heading_corroborated(bool corroborated) { policy_.set_heading_corroborated(corroborated); }
  /// The sensors sit rigidly on their segments: AxisStepPolicy::set_rigid_mounts.
  void set_rigid_mounts(bool rigid) { policy_.set_rigid_mounts(rigid); }

  /// Unit flexion axis in IMU1 coordinates (sign arbitrary). e_x before the first estimate.
  const Vec3& flexion_axis() const { return policy_.state().flexion_axis; }
  /// Unit pronation axis in IMU2 coordinates (sign arbitrary). e_y before the first estimate.
  const Vec3& pronation_axis() const { return policy_.state().pronation_axis; }
  /// An estimate exists (at least one optimisation step was taken).
  bool has_estimate() const { return policy_.state().has_estimate; }
  /// Converged: see JointAxisEstimatorParams::converged_* and docs/axis-estimator.md.
  bool converged() const { return policy_.state().converged; }
  /// Multi-start search still running (the estimate is the best start so far).
  bool searching() const { return policy_.state().searching; }
  /// RMS residual at the estimate [rad/s].
  double rms_residual_rad_s() const { return policy_.state().rms_residual_rad_s; }
  /// RMS residual / RMS |w_r|: 0 for a perfect 2-DoF joint [1].
  double residual_ratio() const { return policy_.state().residual_ratio; }
  /// Formal 1-sigma angular uncertainty of each axis from sigma^2 (J^T J)^-1 [deg].
  double flexion_axis_std_deg() const { return policy_.state().flexion_std_deg; }
  double pronation_axis_std_deg() const { return policy_.state().pronation_std_deg; }
  /// Excitation figures of the window (see min_minor_rate_rad_s) [rad/s].
  double minor_rate_upper_rad_s() const { return window_.state().minor_rate_upper_rad_s; }
  double minor_rate_fore_rad_s() const { return window_.state().minor_rate_fore_rad_s; }
  /// Information rates at the last evaluated pair (see min_information_rate_rad_s) [rad/s].
  double information_flexion_rad_s() const { return policy_.information().flexion_rad_s; }
  double information_pronation_rad_s() const { return policy_.information().pronation_rad_s; }
  int window_samples() const { return window_.state().count; }
  uint64_t rejected_samples() const { return window_.state().rejected_samples; }
  uint64_t steps_total() const { return policy_.state().steps_total; }
  uint64_t restarts() const { return policy_.state().restarts; }
  HoldReason last_hold() const { return policy_.state().last_hold; }
  const Params& params() const { return policy_.params(); }

  /// Heading offset delta with R(1<-2) = R1^T Rz(delta) R2, low-pass filtered (see
  /// heading_time_constant_s) [rad], in (-pi, pi]. 0 in fixed mode.
  double heading_offset_rad() const {
    const Eigen::Vector2d& h = policy_.state().heading_output;
    return portable_atan2(h[1], h[0]);
  }
  /// The window estimate of delta behind heading_offset_rad() [rad].
  double heading_window_rad() const {
    const Eigen::Vector2d& h = policy_.state().heading;
    return portable_atan2(h[1], h[0]);
  }
  /// delta was observable at the last step (information above min_heading_information_rad_s).
  bool heading_observable() const { return policy_.information().heading_observable; }
  /// Information rate of delta at the last evaluated estimate [rad/s per rad].
  double heading_information_rad_s() const { return policy_.information().heading_rad_s; }
  /// Formal 1-sigma uncertainty of delta [deg] (180 before the first estimate).
  double heading_std_deg() const { return policy_.state().heading_std_deg; }
  /// Rating 0..1: 0 while delta is held (unobservable, at rest, not yet estimated, fixed mode);
  /// else min(1, information / (2 min_heading_information_rad_s)) scaled down as the formal std
  /// approaches 2 deg.
  double heading_rating() const { return policy_.state().heading_rating; }

  /// Cost, gradient and Gauss-Newton matrix of the current window at (a, b, delta), through the
  /// same pass as step() (delta only used in estimated mode). For tests and tools; no heap, but
  /// not meant for the tick path.
  /// Cost, gradient and Gauss-Newton matrix of the current window at (a, b, delta), through the
  /// same pass as step() (delta only used in estimated mode). For tests and tools; no heap, but
  /// not meant for the tick path.
  AxisCostEvaluation evaluate(const Vec3& flexion_axis_guess, const Vec3& pronation_axis_guess,
                              double heading_rad = 0.0) const {
    AxisCostEvaluation out;
    const Vec3 a = axis_detail::safe_unit(flexion_axis_guess, Vec3::UnitX());
    const Vec3 b = axis_detail::safe_unit(pronation_axis_guess, Vec3::UnitY());
    out.flexion_tangent = axis_detail::tangent_basis(a);
    out.pronation_tangent = axis_detail::tangent_basis(b);
    const auto sums = any_pass(a, out.flexion_tangent, b, out.pronation_tangent,
                               Eigen::Vector2d(std::cos(heading_rad), std::sin(heading_rad)));
    out.cost = sums.cost;
    out.gradient = 2.0 * sums.half_gradient;
    out.gauss_newton = sums.gauss_newton;
    out.samples = window_.state().count;
    out.degenerate_samples = sums.degenerate;
    return out;
  }

 protected:
  // The parts of a step that do not depend on the step rule, for variants of the rule in tests and
  // benchmarks: the gates, the pass at the point the policy chose, the degenerate hold, the axis
  // prior and the information gate. False when the step ends in a hold (report filled).
  bool evaluate_step(axis_detail::StepEvaluation& ev, StepReport& report) {
    const Params& p = policy_.params();
    const axis_detail::AxisWindowState& w = window_.state();
    const auto held = [&](HoldReason why) {
      policy_.hold(report, why);
      return false;
    };
    if (w.last_push_rejected) return held(HoldReason::bad_sample);
    if (w.count < p.min_samples) return held(HoldReason::window_filling);
    if (w.still_run >= p.rest_hold_samples || w.moving_count < p.min_moving_samples) return held(HoldReason::at_rest);
    window_.update_excitation();
    if (w.minor_rate_upper_rad_s < p.min_minor_rate_rad_s || w.minor_rate_fore_rad_s < p.min_minor_rate_rad_s) {
      return held(HoldReason::low_excitation);
    }
    policy_.select(ev, report);
    const axis_detail::Hypothesis& h = policy_.hypothesis(ev.index);
    // The accepted pair's cost on this window is kept up to date by push() (cost_tracked), so a
    // candidate needs one pass only.
    const bool need_accepted = ev.candidate && !h.cost_tracked;
    ev.window = any_pass(ev.flexion, ev.flexion_tangent, ev.pronation, ev.pronation_tangent, ev.heading);
    ev.accepted_cost = need_accepted ? window_.cost(h.flexion, h.pronation, h.heading, policy_.estimating_heading(),
                                                    p.degenerate_sin_min)
                                     : h.cost;
    ev.samples = static_cast<double>(w.count);
    ev.mean_square_rate = w.mean_square_rate;
    ev.moving_samples = w.moving_count;
    return policy_.assess(ev, report);
  }

  axis_detail::AxisWindow<kWindow> window_;
  axis_detail::AxisStepPolicy policy_;

 private:
  axis_detail::PassSums any_pass(const Vec3& a, const axis_detail::Tangent& ta, const Vec3& b,
                                 const axis_detail::Tangent& tb, const Eigen::Vector2d& heading) const {
    const double sin_min = policy_.params().degenerate_sin_min;
    const float degenerate_sin2 = static_cast<float>(sin_min * sin_min);
    if (policy_.estimating_heading()) {
      return axis_detail::pass_heading(window_.columns(), a, ta, b, tb, heading, degenerate_sin2);
    }
    return axis_detail::pass_fixed(window_.columns(), a, ta, b, tb, degenerate_sin2);
  }

  // Keep the tracked hypotheses' costs current as the sample in slot enters (+1) or leaves (-1).
  void track_costs(int slot, double sign) {
    const bool heading = policy_.estimating_heading();
    const double sin_min = policy_.params().degenerate_sin_min;
    policy_.track_costs(sign, [&](const Vec3& a, const Vec3& b, const Eigen::Vector2d& d) {
      return window_.sample_cost(slot, a, b, d, heading, sin_min);
    });
  }
};

}  // namespace elbowcal
