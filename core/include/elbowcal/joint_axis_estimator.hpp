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
// No heap, no exceptions, no I/O after construction; the window is fixed-size storage inside the
// object (about 80 * kWindow bytes).
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>

#include "elbowcal/tracker_types.hpp"
#include "elbowcal/types.hpp"

namespace elbowcal {

/// How step() moves the estimate.
enum class AxisMethod : uint8_t {
  levenberg_marquardt,  ///< damped Gauss-Newton, a step is kept only if it lowers the window cost
  gradient_descent,     ///< the seed's plain fixed-step gradient descent (for comparison only)
};
const char* to_string(AxisMethod m);

/// What R(1<-2)'s heading is (issue 6): R(1<-2) = R1^T Rz(delta) R2, Rz about the common vertical.
enum class AxisHeadingMode : uint8_t {
  fixed,      ///< delta = 0: trust the filters' headings (9D); the estimator as in issue 2
  estimated,  ///< delta estimated with the axes from the joint constraint (6D, disturbed field)
};
const char* to_string(AxisHeadingMode m);

using Vec5 = Eigen::Matrix<double, 5, 1>;
using Mat5 = Eigen::Matrix<double, 5, 5>;

/// Tuning of the estimator. Units in the names; defaults are the values used on 100 Hz data.
struct JointAxisEstimatorParams {
  AxisMethod method = AxisMethod::levenberg_marquardt;  ///< step rule; default LM
  AxisHeadingMode heading_mode = AxisHeadingMode::fixed;  ///< default fixed (delta = 0)
  /// Heading only: the published offset follows the window estimate through a first-order low
  /// pass with this time constant [s]; default 1.0. (The window estimate itself lags a drift by
  /// about half the window.)
  double heading_time_constant_s = 1.0;
  /// Heading only: the published offset snaps to the window estimate when they differ by more than
  /// this [deg]; default 20. A drift never moves the window estimate that far in one step, a
  /// resolved start-up ambiguity or a restart does (the filter would otherwise lag it by seconds).
  double heading_snap_deg = 20.0;
  double sample_rate_hz = 100.0;  ///< tick rate, for the time constant [Hz]; default 100
  /// Heading only: information rate of delta, 1 / sqrt(n (J^T J)^-1_dd), below which delta is held
  /// (axes near vertical, heading unobservable) [rad/s per rad]; default 0.15.
  double min_heading_information_rad_s = 0.15;
  /// Heading only: once converged, the axes (constant in their sensors) get a prior worth this many
  /// windows of the information they had at convergence [windows]; default 3, 0 disables. Without
  /// it a window whose motion leaves delta only weakly observable lets delta and the flexion axis
  /// trade off (both wrong by several degrees); with it that window determines delta given the axes.
  double axis_prior_windows = 3.0;
  /// Heading only: the prior's mean follows the accepted axes through a low pass on the sphere with
  /// this time constant [s]; default 30.
  double axis_prior_time_constant_s = 30.0;
  /// Heading only: the prior joins the system after this long of updating steps since convergence
  /// (its mean meanwhile is the running mean of the axes) [s]; default 5 (one window at M = 500).
  double axis_prior_delay_s = 5.0;
  /// Heading only: starting offsets per axis pair, spread evenly over the circle (2: 0 and pi,
  /// resolving the ambiguity at start-up) [1..2]; default 2.
  int num_heading_starts = 2;
  /// Samples in the window before the first step [samples]; default 100 (1 s at 100 Hz).
  int min_samples = 100;
  /// |w_r| below this counts as a still sample [rad/s]; default 0.1 (5.7 deg/s).
  double rest_rate_rad_s = 0.1;
  /// This many newest samples all still: freeze (at_rest) [samples]; default 25 (0.25 s).
  int rest_hold_samples = 25;
  /// Fewer moving samples than this in the window: at_rest [samples]; default 50.
  int min_moving_samples = 50;
  /// Excitation gate: RMS relative rate orthogonal to the dominant rotation direction, required in
  /// both the IMU1 and the IMU2 frame (one DoF only gives ~0 in both) [rad/s]; default 0.15.
  double min_minor_rate_rad_s = 0.15;
  /// Information gate, only once converged (it protects a converged estimate from a window whose
  /// motion no longer determines an axis): the information rate of an axis is
  /// 1 / sqrt(n * trace of its 2x2 block of (J^T J)^-1), the RMS residual one radian of that axis's
  /// error would cause [rad/s]. A step needs both rates above max(min_information_rate_rad_s,
  /// information_hold_fraction * reference), the reference being the rate when convergence was
  /// declared, raised by larger rates and relaxed over information_reference_steps.
  double min_information_rate_rad_s = 0.03;  ///< absolute floor [rad/s]; default 0.03
  double information_hold_fraction = 0.3;    ///< relative floor [1]; default 0.3
  int information_reference_steps = 3000;    ///< relaxation of the reference [steps]; default 3000
  /// |a x R b| below this is treated as degenerate: the residual's denominator is clamped there and
  /// the sample is counted as degenerate [1]; default 0.05 (a and R b within 2.9 deg).
  double degenerate_sin_min = 0.05;
  /// More degenerate samples than this fraction of the window: hold (degenerate_axes) [1]; 0.5.
  double degenerate_fraction_max = 0.5;
  /// Starting pairs tried at start-up and on a restart (axes e_x, e_y, e_z combined) [1..9]; 9.
  int num_starts = 9;
  /// Steps given to every start before the lowest-cost one is kept [steps]; default 12.
  int search_steps = 12;
  /// Restart the multi-start search when not converged after this many steps [steps]; 1500.
  int restart_after_steps = 1500;
  /// Restart the search after this many consecutive degenerate holds [ticks]; default 200.
  int restart_after_degenerate_ticks = 200;
  double lm_lambda_initial = 1e-2;  ///< initial LM damping, relative to diag(J^T J) [1]
  double lm_lambda_min = 1e-9;      ///< floor of the damping [1]
  double lm_lambda_max = 1e6;       ///< ceiling of the damping [1]
  double lm_lambda_down = 0.3;      ///< damping factor after an accepted step [1]
  double lm_lambda_up = 8.0;        ///< damping factor after a rejected step [1]
  /// Largest tangent-space step per axis and tick [rad]; default 0.5.
  double max_step_rad = 0.5;
  /// Gradient descent only: step = -gd_step_size_s2 * grad(J / n) [s^2]; default 0.05.
  double gd_step_size_s2 = 0.05;
  /// converged(): both formal axis std-devs below this [deg]; default 0.5.
  double converged_std_deg = 0.5;
  /// converged(): the accepted step moved each axis by less than this [deg]; default 0.1.
  double converged_step_deg = 0.1;
  /// converged(): RMS residual / RMS |w_r| below this (does the data fit a 2-DoF joint?) [1]; 0.2.
  double converged_residual_ratio_max = 0.2;
  /// converged(): the three conditions above held for this many consecutive steps [steps]; 50.
  int converged_hold_steps = 50;
  /// Heading estimated: moving samples the window must hold before convergence [samples], default
  /// 400 (4 s of the 5 s window at 100 Hz). With delta free, a window of 3 s of motion can fit a flexion axis
  /// 2.5 deg off with a formal std-dev below 0.1 deg (docs/accuracy.md); the converged axes' prior
  /// would then keep it. Capped at 4/5 of the window's capacity (a window shorter than 500 samples
  /// could otherwise never converge in 6D).
  int heading_converge_min_moving_samples = 400;
};

/// Outcome of one step().
struct AxisStepReport {
  bool updated = false;                 ///< the estimate moved on this tick
  HoldReason hold = HoldReason::none;   ///< why not, when !updated (none when updated)
  double cost_per_sample = 0.0;         ///< J / n at the current estimate [rad^2/s^2] (0 if no pass)
  int hypothesis = -1;                  ///< index of the start that was stepped (-1: none)
};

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

namespace axis_detail {

/// Orthonormal tangent basis (t1, t2) of the unit sphere at unit v: t1 = v x e_i / |.| with e_i the
/// coordinate axis least aligned with v (|v_i| smallest), t2 = v x t1. Defined everywhere.
Eigen::Matrix<double, 3, 2> tangent_basis(const Vec3& v);
/// Move on the sphere: normalise(v + T u). No chart, no pole.
Vec3 retract(const Vec3& v, const Eigen::Matrix<double, 3, 2>& tangent, const Eigen::Vector2d& u);
/// Starting pair number i (0..8): combinations of e_x, e_y, e_z, most distinct first.
void start_pair(int i, Vec3& flexion, Vec3& pronation);
/// Move on the unit circle: normalise(h + du * (-h_y, h_x)) (the heading as (cos, sin), no trig).
Eigen::Vector2d rotate_heading(const Eigen::Vector2d& h, double du);
/// Angle between unit vectors regardless of sign [rad] (the cost cannot tell a from -a).
double axis_angle_rad(const Vec3& u, const Vec3& v);
/// |u x v| for unit vectors: the sine of the angle, ~ the angle [rad] for small moves (no trig, so
/// decisions based on it are bit-identical across hosts).
inline double axis_sine(const Vec3& u, const Vec3& v) { return u.cross(v).norm(); }
/// Largest eigenvalue-free excitation figure of a 3x3 second-moment matrix S (sum of w w^T over n):
/// sqrt of (sum of the two smaller eigenvalues), approximated without trigonometry as
/// sqrt(c2 / tr), c2 = (tr^2 - |S|_F^2) / 2 the second invariant [rad/s].
double minor_rate_rad_s(const Eigen::Matrix3d& second_moment_per_sample);

/// Sums of one pass over the window (see JointAxisEstimator::pass).
struct PassSums {
  double cost = 0.0;          ///< sum e^2 at the evaluation point
  Vec5 half_gradient = Vec5::Zero();  ///< sum J_k^T e_k
  Mat5 gauss_newton = Mat5::Zero();   ///< sum J_k^T J_k
  int degenerate = 0;         ///< samples clamped at the evaluation point
};

/// Four float lanes (GCC/Clang vector extension); comparisons give I4 lane masks (-1 / 0).
typedef float F4 __attribute__((vector_size(16)));
typedef int32_t I4 __attribute__((vector_size(16)));
inline F4 splat(float x) { return F4{x, x, x, x}; }
inline F4 load4(const float* p) {
  F4 v;
  __builtin_memcpy(&v, p, sizeof v);
  return v;
}
/// load4 from a 16-byte aligned address (lets SSE fold the load into an arithmetic operand).
inline F4 load4_aligned(const float* p) { return load4(static_cast<const float*>(__builtin_assume_aligned(p, 16))); }

/// Quantisation of rates for the exact (integer) excitation sums: 2^-14 rad/s per count.
constexpr double kRateCountsPerRadS = 16384.0;
constexpr double kRateClampRadS = 100.0;  ///< rates are clamped to +-100 rad/s before quantising

}  // namespace axis_detail

template <int kWindow>
class JointAxisEstimator {
  static_assert(kWindow >= 16, "window too short to estimate 4 parameters");

 public:
  using Params = JointAxisEstimatorParams;
  using StepReport = AxisStepReport;
  static constexpr int kWindowSamples = kWindow;
  static constexpr int kMaxStarts = 18;  // 9 axis pairs x 2 heading starts

  explicit JointAxisEstimator(const Params& params = {})
      : params_(sanitised(params)) {
    // A plain cosine series (the threshold must be the same bits on every host; |x| <= pi).
    const double x = params_.heading_snap_deg * kRadPerDeg;
    double term = 1.0;
    snap_cos_ = 1.0;
    for (int k = 1; k <= 12; ++k) {
      term *= -x * x / static_cast<double>((2 * k - 1) * (2 * k));
      snap_cos_ += term;
    }
    reset();
  }

  /// Forget the window and the estimate; the next motion starts a new multi-start search.
  void reset() {
    for (auto& column : columns_) column.fill(0.0f);
    rate_counts_upper_.fill({0, 0, 0});
    rate_counts_fore_.fill({0, 0, 0});
    moving_.fill(0);
    state_ = State{};
    start_search(false);
  }

  /// Keep the window but restart the optimisation from one given pair (no multi-start search).
  void start_from(const Vec3& flexion_axis_guess, const Vec3& pronation_axis_guess, double heading_rad = 0.0) {
    const Vec3 a = safe_unit(flexion_axis_guess, Vec3::UnitX());
    const Vec3 b = safe_unit(pronation_axis_guess, Vec3::UnitY());
    state_.num_hypotheses = 1;
    state_.searching = false;
    const double d = std::isfinite(heading_rad) ? heading_rad : 0.0;
    init_hypothesis(state_.hypotheses[0], a, b, Eigen::Vector2d(std::cos(d), std::sin(d)));
    state_.heading = state_.hypotheses[0].heading;
    state_.heading_output = state_.heading;
    state_.best = 0;
    state_.has_estimate = true;
    state_.flexion_axis = a;
    state_.pronation_axis = b;
    clear_convergence();
  }

  /// Add one sample: gyro rates in each sensor's frame [rad/s], orientations sensor-to-earth.
  /// A non-finite or zero-norm input is rejected (counted) and never enters the window.
  void push(const Vec3& gyr_upper_rad_s, const Vec3& gyr_fore_rad_s, const Quat& q_upper,
            const Quat& q_fore) {
    const double nu = q_upper.squaredNorm();
    const double nf = q_fore.squaredNorm();
    if (!gyr_upper_rad_s.allFinite() || !gyr_fore_rad_s.allFinite() || !q_upper.coeffs().allFinite() ||
        !q_fore.coeffs().allFinite() || !(nu > 0.25 && nu < 4.0) || !(nf > 0.25 && nf < 4.0)) {
      ++state_.rejected_samples;
      state_.last_push_rejected = true;
      return;
    }
    state_.last_push_rejected = false;
    const Mat3 r1 = q_upper.normalized().toRotationMatrix();
    const Mat3 r2 = q_fore.normalized().toRotationMatrix();
    const bool heading = estimating_heading();
    // R(1<-2) with the current heading estimate (fixed mode: delta = 0).
    const Mat3 r = heading ? Mat3(r1.transpose() * rz(state_.heading) * r2) : Mat3(r1.transpose() * r2);
    const Vec3 w_rel_upper = -gyr_upper_rad_s + r * gyr_fore_rad_s;
    const Vec3 w_rel_fore = r.transpose() * w_rel_upper;
    // M = -[w_r]x R = [w1]x R - R [w2]x, so that N = a^T M b = w_r . (a x R b).
    Mat3 m;
    for (int j = 0; j < 3; ++j) m.col(j) = -w_rel_upper.cross(Vec3(r.col(j)));

    const int slot = state_.head;
    if (state_.count == kWindow) {
      remove_excitation(slot);
      track_costs(slot, -1.0);
    }
    if (heading) {
      // Earth-frame layout: R1, R2, R1 w1, R2 w2 (the heading enters per step).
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
      for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
          columns_[3 * i + j][slot] = static_cast<float>(m(i, j));
          columns_[9 + 3 * i + j][slot] = static_cast<float>(r(i, j));
        }
      }
    }
    add_excitation(slot, w_rel_upper, w_rel_fore);
    track_costs(slot, +1.0);
    state_.head = (slot + 1) % kWindow;
    if (state_.count < kWindow) ++state_.count;
    if (moving_[slot] != 0) {
      state_.still_run = 0;
    } else if (state_.still_run < kWindow) {
      ++state_.still_run;
    }
  }

  /// Exactly one optimisation step on the window (or a hold, with the reason).
  StepReport step() {
    StepReport report;
    if (state_.last_push_rejected) return hold(report, HoldReason::bad_sample);
    if (state_.count < params_.min_samples) return hold(report, HoldReason::window_filling);
    if (state_.still_run >= params_.rest_hold_samples || state_.moving_count < params_.min_moving_samples) {
      return hold(report, HoldReason::at_rest);
    }
    update_excitation();
    if (state_.minor_rate_upper_rad_s < params_.min_minor_rate_rad_s ||
        state_.minor_rate_fore_rad_s < params_.min_minor_rate_rad_s) {
      return hold(report, HoldReason::low_excitation);
    }

    int index = state_.best;
    if (state_.searching) {
      index = state_.round_robin;
      state_.round_robin = (state_.round_robin + 1) % state_.num_hypotheses;
    }
    Hypothesis& h = state_.hypotheses[index];
    report.hypothesis = index;
    const bool gd = params_.method == AxisMethod::gradient_descent;
    const bool candidate = h.has_candidate && !gd;
    const Vec3 eval_a = candidate ? h.candidate_flexion : h.flexion;
    const Vec3 eval_b = candidate ? h.candidate_pronation : h.pronation;
    const Eigen::Vector2d eval_d = candidate ? h.candidate_heading : h.heading;
    const auto ta = axis_detail::tangent_basis(eval_a);
    const auto tb = axis_detail::tangent_basis(eval_b);
    // The accepted pair's cost on this window is kept up to date by push() (cost_tracked), so a
    // candidate needs one pass only.
    const bool need_other = candidate && !h.cost_tracked;
    const axis_detail::PassSums sums = any_pass(eval_a, ta, eval_b, tb, eval_d);
    const double accepted_cost = need_other ? window_cost(h.flexion, h.pronation, h.heading) : h.cost;
    const double n = static_cast<double>(state_.count);
    ++h.steps;
    ++state_.steps_total;

    const bool degenerate = static_cast<double>(sums.degenerate) > params_.degenerate_fraction_max * n;
    if (degenerate && !candidate) {
      h.cost = sums.cost;
      h.cost_tracked = true;
      h.has_system = false;
      h.degenerate = true;
      finish_search_if_done();
      if (++state_.degenerate_ticks >= params_.restart_after_degenerate_ticks) start_search(true);
      report.cost_per_sample = sums.cost / n;
      return hold(report, HoldReason::degenerate_axes);
    }
    state_.degenerate_ticks = 0;
    // Heading mode, once converged: the axis prior joins the system (not the window cost h.cost,
    // which push() keeps current); the axes' information gates use the window alone.
    axis_detail::PassSums system = sums;
    const bool prior = add_axis_prior(system, eval_a, ta, eval_b, tb);
    information_rates(sums.gauss_newton, system.gauss_newton, n);
    const bool informed = !state_.converged || information_sufficient();

    HoldReason reason = HoldReason::none;
    double moved_rad = 0.0;
    if (candidate) {
      const double candidate_total = sums.cost + (prior ? axis_prior_cost(eval_a, eval_b) : 0.0);
      const double accepted_total = accepted_cost + (prior ? axis_prior_cost(h.flexion, h.pronation) : 0.0);
      if (!degenerate && informed && candidate_total <= accepted_total) {
        moved_rad = std::max(axis_detail::axis_sine(h.flexion, eval_a), axis_detail::axis_sine(h.pronation, eval_b));
        h.flexion = eval_a;
        h.pronation = eval_b;
        h.heading = eval_d;
        store_system(h, system, ta, tb);
        h.lambda = std::max(h.lambda * params_.lm_lambda_down, params_.lm_lambda_min);
        report.updated = true;
      } else {
        // Rejected: keep the accepted pair, damp harder and re-linearise there on the next tick.
        h.cost = accepted_cost;
        h.cost_tracked = true;
        h.lambda = std::min(h.lambda * params_.lm_lambda_up, params_.lm_lambda_max);
        h.has_candidate = false;
        h.has_system = false;
        h.relinearise = true;
        reason = degenerate ? HoldReason::degenerate_axes
                            : (informed ? HoldReason::step_rejected : HoldReason::low_excitation);
      }
    } else {
      // Fresh linearisation at the accepted pair: the first one of a start counts as an update
      // (the estimate and its quality now exist), the one after a rejection does not.
      store_system(h, system, ta, tb);
      if (!informed && !gd) {
        reason = HoldReason::low_excitation;
        h.relinearise = true;
      } else if (h.relinearise && !gd) {
        reason = HoldReason::step_rejected;
        h.relinearise = false;
      } else {
        report.updated = true;
        h.relinearise = false;
      }
    }

    if (h.has_system && !informed && !gd) {
      // Not enough information at the accepted pair: keep it, re-linearise next tick.
      h.has_system = false;
    } else if (h.has_system) {
      if (gd) {
        moved_rad = gradient_step(h, n);
        report.updated = true;
        reason = HoldReason::none;
      } else {
        propose(h);
      }
    }
    report.cost_per_sample = h.cost / n;
    finish_search_if_done();
    publish(index, moved_rad, report.updated);
    if (report.updated) return report;
    return hold(report, reason);
  }

  /// Unit flexion axis in IMU1 coordinates (sign arbitrary). e_x before the first estimate.
  const Vec3& flexion_axis() const { return state_.flexion_axis; }
  /// Unit pronation axis in IMU2 coordinates (sign arbitrary). e_y before the first estimate.
  const Vec3& pronation_axis() const { return state_.pronation_axis; }
  /// An estimate exists (at least one optimisation step was taken).
  bool has_estimate() const { return state_.has_estimate; }
  /// Converged: see JointAxisEstimatorParams::converged_* and docs/axis-estimator.md.
  bool converged() const { return state_.converged; }
  /// Multi-start search still running (the estimate is the best start so far).
  bool searching() const { return state_.searching; }
  /// RMS residual at the estimate [rad/s].
  double rms_residual_rad_s() const { return state_.rms_residual_rad_s; }
  /// RMS residual / RMS |w_r|: 0 for a perfect 2-DoF joint [1].
  double residual_ratio() const { return state_.residual_ratio; }
  /// Formal 1-sigma angular uncertainty of each axis from sigma^2 (J^T J)^-1 [deg].
  double flexion_axis_std_deg() const { return state_.flexion_std_deg; }
  double pronation_axis_std_deg() const { return state_.pronation_std_deg; }
  /// Excitation figures of the window (see min_minor_rate_rad_s) [rad/s].
  double minor_rate_upper_rad_s() const { return state_.minor_rate_upper_rad_s; }
  double minor_rate_fore_rad_s() const { return state_.minor_rate_fore_rad_s; }
  /// Information rates at the last evaluated pair (see min_information_rate_rad_s) [rad/s].
  double information_flexion_rad_s() const { return state_.information_flexion_rad_s; }
  double information_pronation_rad_s() const { return state_.information_pronation_rad_s; }
  int window_samples() const { return state_.count; }
  uint64_t rejected_samples() const { return state_.rejected_samples; }
  uint64_t steps_total() const { return state_.steps_total; }
  uint64_t restarts() const { return state_.restarts; }
  HoldReason last_hold() const { return state_.last_hold; }
  const Params& params() const { return params_; }

  /// Heading offset delta with R(1<-2) = R1^T Rz(delta) R2, low-pass filtered (see
  /// heading_time_constant_s) [rad], in (-pi, pi]. 0 in fixed mode.
  double heading_offset_rad() const { return std::atan2(state_.heading_output[1], state_.heading_output[0]); }
  /// The window estimate of delta behind heading_offset_rad() [rad].
  double heading_window_rad() const { return std::atan2(state_.heading[1], state_.heading[0]); }
  /// delta was observable at the last step (information above min_heading_information_rad_s).
  bool heading_observable() const { return state_.heading_observable; }
  /// Information rate of delta at the last evaluated estimate [rad/s per rad].
  double heading_information_rad_s() const { return state_.information_heading_rad_s; }
  /// Formal 1-sigma uncertainty of delta [deg] (180 before the first estimate).
  double heading_std_deg() const { return state_.heading_std_deg; }
  /// Rating 0..1: 0 while delta is held (unobservable, at rest, not yet estimated, fixed mode);
  /// else min(1, information / (2 min_heading_information_rad_s)) scaled down as the formal std
  /// approaches 2 deg.
  double heading_rating() const { return state_.heading_rating; }

  /// Cost, gradient and Gauss-Newton matrix of the current window at (a, b, delta), through the
  /// same pass as step() (delta only used in estimated mode). For tests and tools; no heap, but
  /// not meant for the tick path.
  AxisCostEvaluation evaluate(const Vec3& flexion_axis_guess, const Vec3& pronation_axis_guess,
                              double heading_rad = 0.0) const {
    AxisCostEvaluation out;
    const Vec3 a = safe_unit(flexion_axis_guess, Vec3::UnitX());
    const Vec3 b = safe_unit(pronation_axis_guess, Vec3::UnitY());
    out.flexion_tangent = axis_detail::tangent_basis(a);
    out.pronation_tangent = axis_detail::tangent_basis(b);
    const auto sums = any_pass(a, out.flexion_tangent, b, out.pronation_tangent,
                               Eigen::Vector2d(std::cos(heading_rad), std::sin(heading_rad)));
    out.cost = sums.cost;
    out.gradient = 2.0 * sums.half_gradient;
    out.gauss_newton = sums.gauss_newton;
    out.samples = state_.count;
    out.degenerate_samples = sums.degenerate;
    return out;
  }

 private:
  static constexpr int kLanes = 4;
  static constexpr int kBlock = 8;  // lane iterations per float block sum
  static constexpr int kHeadingBlock = 32;  // the same for pass_heading (128 samples: 4 blocks at M = 500)
  static constexpr int kPadded = (kWindow + kLanes - 1) / kLanes * kLanes;
  using Tangent = Eigen::Matrix<double, 3, 2>;
  using Rates = std::array<int32_t, 3>;

  struct Hypothesis {
    Vec3 flexion = Vec3::UnitX();
    Vec3 pronation = Vec3::UnitY();
    Vec3 candidate_flexion = Vec3::UnitX();
    Vec3 candidate_pronation = Vec3::UnitY();
    Eigen::Vector2d heading = Eigen::Vector2d::UnitX();            // (cos delta, sin delta)
    Eigen::Vector2d candidate_heading = Eigen::Vector2d::UnitX();
    bool has_candidate = false;
    bool has_system = false;
    bool degenerate = false;   // most samples degenerate at the accepted pair
    bool cost_tracked = false; // cost is J at the accepted pair on the current window (push keeps it)
    bool relinearise = false;  // the last candidate was rejected
    double cost = 0.0;  // J at the accepted pair on the latest window it was evaluated on
    double lambda = 1e-2;
    Mat5 gauss_newton = Mat5::Zero();
    Vec5 half_gradient = Vec5::Zero();
    Tangent flexion_tangent = Tangent::Zero();
    Tangent pronation_tangent = Tangent::Zero();
    int steps = 0;
  };

  struct State {
    int head = 0;
    int count = 0;
    int still_run = 0;
    int moving_count = 0;
    bool last_push_rejected = false;
    uint64_t rejected_samples = 0;
    uint64_t steps_total = 0;
    uint64_t restarts = 0;
    // Exact integer second moments of the quantised relative rate in each frame (xx xy xz yy yz zz).
    std::array<int64_t, 6> moment_upper{};
    std::array<int64_t, 6> moment_fore{};
    double minor_rate_upper_rad_s = 0.0;
    double minor_rate_fore_rad_s = 0.0;
    double mean_square_rate = 0.0;  // window mean of |w_r|^2 [rad^2/s^2]
    double information_flexion_rad_s = 0.0;
    double information_pronation_rad_s = 0.0;
    double information_heading_rad_s = 0.0;
    bool heading_observable = false;
    Eigen::Vector2d heading = Eigen::Vector2d::UnitX();         // shown hypothesis (window estimate)
    Eigen::Vector2d heading_output = Eigen::Vector2d::UnitX();  // low-pass filtered
    bool heading_output_valid = false;
    double heading_std_deg = 180.0;
    double heading_rating = 0.0;
    double information_reference_flexion = 0.0;
    double information_reference_pronation = 0.0;
    bool prior_started = false;                // heading mode: prior mean tracked since convergence
    bool prior_active = false;                 // heading mode: axis prior in the system
    int prior_steps = 0;                       // updating steps since the mean started
    Vec3 prior_flexion = Vec3::UnitX();        // prior mean (sign follows the estimate)
    Vec3 prior_pronation = Vec3::UnitY();
    double prior_weight_flexion = 0.0;         // prior precision per tangent direction [rad^2/s^2]
    double prior_weight_pronation = 0.0;
    std::array<Hypothesis, kMaxStarts> hypotheses{};
    int num_hypotheses = 1;
    int round_robin = 0;
    int best = 0;
    bool searching = true;
    int degenerate_ticks = 0;
    int steps_since_search = 0;
    bool has_estimate = false;
    Vec3 flexion_axis = Vec3::UnitX();
    Vec3 pronation_axis = Vec3::UnitY();
    double rms_residual_rad_s = 0.0;
    double residual_ratio = 1.0;
    double flexion_std_deg = 180.0;
    double pronation_std_deg = 180.0;
    int converged_run = 0;
    bool converged = false;
    HoldReason last_hold = HoldReason::window_filling;
  };

  static Params sanitised(Params p) {
    if (p.num_starts < 1) p.num_starts = 1;
    if (p.num_starts > kMaxStarts) p.num_starts = kMaxStarts;
    if (p.min_samples < 16) p.min_samples = 16;
    if (p.min_samples > kWindow) p.min_samples = kWindow;
    if (p.search_steps < 1) p.search_steps = 1;
    if (!(p.degenerate_sin_min > 1e-6)) p.degenerate_sin_min = 1e-6;
    if (p.num_heading_starts < 1) p.num_heading_starts = 1;
    if (p.num_heading_starts > 2) p.num_heading_starts = 2;
    if (p.heading_mode == AxisHeadingMode::fixed) p.num_heading_starts = 1;
    if (p.num_starts * p.num_heading_starts > kMaxStarts) p.num_starts = kMaxStarts / p.num_heading_starts;
    if (!(p.sample_rate_hz > 0.0)) p.sample_rate_hz = 100.0;
    if (!(p.heading_time_constant_s >= 0.0)) p.heading_time_constant_s = 0.0;
    if (!(p.heading_snap_deg > 0.0 && p.heading_snap_deg <= 180.0)) p.heading_snap_deg = 90.0;
    return p;
  }

  static Vec3 safe_unit(const Vec3& v, const Vec3& fallback) {
    const double n = v.norm();
    if (!(n > 1e-9) || !std::isfinite(n)) return fallback;
    return v / n;
  }

  StepReport hold(StepReport& r, HoldReason why) {
    r.updated = false;
    r.hold = why;
    state_.last_hold = why;
    if (why == HoldReason::at_rest || why == HoldReason::low_excitation || why == HoldReason::window_filling ||
        why == HoldReason::degenerate_axes) {
      state_.heading_observable = false;  // delta held at its last value
      state_.heading_rating = 0.0;
    }
    return r;
  }

  // The moving samples a heading window needs before convergence: the parameter, capped at 4/5 of
  // the capacity so that every window size can converge.
  int heading_converge_moving_samples() const {
    return std::min(params_.heading_converge_min_moving_samples, kWindow * 4 / 5);
  }

  bool estimating_heading() const { return params_.heading_mode == AxisHeadingMode::estimated; }

  static Mat3 rz(const Eigen::Vector2d& cs) {
    Mat3 m = Mat3::Identity();
    const double c = cs[0];
    const double sn = cs[1];
    m(0, 0) = c;
    m(0, 1) = -sn;
    m(1, 0) = sn;
    m(1, 1) = c;
    return m;
  }

  void init_hypothesis(Hypothesis& h, const Vec3& a, const Vec3& b,
                       const Eigen::Vector2d& heading = Eigen::Vector2d::UnitX()) const {
    h = Hypothesis{};
    h.flexion = a;
    h.pronation = b;
    h.heading = heading;
    h.candidate_heading = heading;
    h.lambda = params_.lm_lambda_initial;
  }

  void clear_convergence() {
    state_.prior_started = false;
    state_.prior_active = false;
    state_.converged = false;
    state_.converged_run = 0;
    state_.steps_since_search = 0;
  }

  // Multi-start: the standard pairs; on a restart the current estimate is kept as start 0.
  void start_search(bool keep_current) {
    const int n = params_.num_starts * params_.num_heading_starts;
    int first = 0;
    if (keep_current && state_.has_estimate) {
      init_hypothesis(state_.hypotheses[0], state_.flexion_axis, state_.pronation_axis, state_.heading);
      first = 1;
      ++state_.restarts;
    }
    for (int i = first; i < n; ++i) {
      Vec3 a;
      Vec3 b;
      const int k = i - first;
      axis_detail::start_pair(k / params_.num_heading_starts, a, b);
      // Heading starts 0 and pi: (cos, sin) = (1, 0) and (-1, 0).
      const double c = (k % params_.num_heading_starts) == 0 ? 1.0 : -1.0;
      init_hypothesis(state_.hypotheses[i], a, b, Eigen::Vector2d(c, 0.0));
    }
    state_.num_hypotheses = n;
    state_.round_robin = 0;
    state_.best = 0;
    state_.searching = n > 1;
    state_.degenerate_ticks = 0;
    clear_convergence();
  }

  void finish_search_if_done() {
    if (!state_.searching) return;
    for (int i = 0; i < state_.num_hypotheses; ++i) {
      if (state_.hypotheses[i].steps < params_.search_steps) return;
    }
    state_.searching = false;
    state_.steps_since_search = 0;
  }

  void remove_excitation(int slot) {
    accumulate_moments(state_.moment_upper, rate_counts_upper_[slot], -1);
    accumulate_moments(state_.moment_fore, rate_counts_fore_[slot], -1);
    state_.moving_count -= moving_[slot];
  }

  void add_excitation(int slot, const Vec3& w_upper, const Vec3& w_fore) {
    rate_counts_upper_[slot] = quantise(w_upper);
    rate_counts_fore_[slot] = quantise(w_fore);
    accumulate_moments(state_.moment_upper, rate_counts_upper_[slot], +1);
    accumulate_moments(state_.moment_fore, rate_counts_fore_[slot], +1);
    moving_[slot] = w_upper.squaredNorm() >= params_.rest_rate_rad_s * params_.rest_rate_rad_s ? 1 : 0;
    state_.moving_count += moving_[slot];
  }

  static Rates quantise(const Vec3& w) {
    Rates q{};
    for (int i = 0; i < 3; ++i) {
      const double c = std::clamp(w[i], -axis_detail::kRateClampRadS, axis_detail::kRateClampRadS);
      q[i] = static_cast<int32_t>(std::lround(c * axis_detail::kRateCountsPerRadS));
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
    const double scale =
        1.0 / (axis_detail::kRateCountsPerRadS * axis_detail::kRateCountsPerRadS * static_cast<double>(count));
    Eigen::Matrix3d m;
    m << static_cast<double>(s[0]), static_cast<double>(s[1]), static_cast<double>(s[2]),
        static_cast<double>(s[1]), static_cast<double>(s[3]), static_cast<double>(s[4]),
        static_cast<double>(s[2]), static_cast<double>(s[4]), static_cast<double>(s[5]);
    return m * scale;
  }

  void update_excitation() {
    const Eigen::Matrix3d su = moment_matrix(state_.moment_upper, state_.count);
    const Eigen::Matrix3d sf = moment_matrix(state_.moment_fore, state_.count);
    state_.minor_rate_upper_rad_s = axis_detail::minor_rate_rad_s(su);
    state_.minor_rate_fore_rad_s = axis_detail::minor_rate_rad_s(sf);
    state_.mean_square_rate = su.trace();
  }

  // One pass over the window: cost, J^T e and J^T J at (a, b) in the tangent bases ta, tb. Per-sample arithmetic in float, 4 samples per
  // vector (GCC/Clang vector extensions: plain IEEE +, -, *, / lane by lane, so the bits are the
  // same on SSE2, NEON and scalar VFP); sums in float over blocks of 32 samples, then in double,
  // in a fixed order. Empty slots are zero and contribute nothing.
  axis_detail::PassSums pass(const Vec3& a, const Tangent& ta, const Vec3& b, const Tangent& tb) const {
    using axis_detail::F4;
    using axis_detail::I4;
    const auto f = [](double x) { return static_cast<float>(x); };
    const float a0 = f(a[0]), a1 = f(a[1]), a2 = f(a[2]);
    const float b0 = f(b[0]), b1 = f(b[1]), b2 = f(b[2]);
    const float p0 = f(ta(0, 0)), p1 = f(ta(1, 0)), p2 = f(ta(2, 0));  // flexion tangent 1
    const float q0 = f(ta(0, 1)), q1 = f(ta(1, 1)), q2 = f(ta(2, 1));  // flexion tangent 2
    const float c0 = f(tb(0, 0)), c1 = f(tb(1, 0)), c2 = f(tb(2, 0));  // pronation tangent 1
    const float e0 = f(tb(0, 1)), e1 = f(tb(1, 1)), e2 = f(tb(2, 1));  // pronation tangent 2
    const F4 eps = axis_detail::splat(f(params_.degenerate_sin_min * params_.degenerate_sin_min));
    const F4 one = axis_detail::splat(1.0f);
    const F4 zero = axis_detail::splat(0.0f);

    // Sums: 0 cost, 1 unused, 2..5 half gradient, 6..15 J^T J upper triangle.
    constexpr int kSums = 16;
    std::array<double, kSums> acc{};
    int64_t degenerate_total = 0;
    // Two loops per block, as in pass_heading: the first computes the residual, weight and
    // gradient terms of each vector into scratch, the second accumulates them. Same arithmetic and
    // order as one fused loop (same bits), but each body is short enough for the out-of-order window
    // to overlap iterations of the division's dependency chain.
    F4 scratch[kBlock][7];  // per vector: g0..g3, N w, w, N^2 w
    for (int k0 = 0; k0 < kPadded; k0 += kBlock * kLanes) {
      std::array<F4, kSums> blk;
      for (auto& x : blk) x = zero;
      I4 degenerate_count = {0, 0, 0, 0};
      const int k_end = std::min(k0 + kBlock * kLanes, kPadded);
      for (int k = k0; k < k_end; k += kLanes) {
        // Aligned: columns_ is 64-byte aligned and kPadded a multiple of 4, so k is a 16-byte step.
        const auto load = [&](int c) { return axis_detail::load4_aligned(&columns_[c][k]); };
        // Row by row (few live values): u = M b and v = R b one component at a time, dotted at
        // once with a and the flexion tangents; w = M^T a and z = R^T a accumulated over rows.
        F4 num, dn_a1, dn_a2, s, ds_a1, ds_a2, w0, w1, w2, z0, z1, z2;
        {
          const F4 m0 = load(0), m1 = load(1), m2 = load(2);
          const F4 r0 = load(9), r1 = load(10), r2 = load(11);
          const F4 u = m0 * b0 + m1 * b1 + m2 * b2;
          const F4 v = r0 * b0 + r1 * b1 + r2 * b2;
          num = u * a0;
          dn_a1 = u * p0;
          dn_a2 = u * q0;
          s = v * a0;
          ds_a1 = v * p0;
          ds_a2 = v * q0;
          w0 = m0 * a0;
          w1 = m1 * a0;
          w2 = m2 * a0;
          z0 = r0 * a0;
          z1 = r1 * a0;
          z2 = r2 * a0;
        }
        {
          const F4 m0 = load(3), m1 = load(4), m2 = load(5);
          const F4 r0 = load(12), r1 = load(13), r2 = load(14);
          const F4 u = m0 * b0 + m1 * b1 + m2 * b2;
          const F4 v = r0 * b0 + r1 * b1 + r2 * b2;
          num += u * a1;
          dn_a1 += u * p1;
          dn_a2 += u * q1;
          s += v * a1;
          ds_a1 += v * p1;
          ds_a2 += v * q1;
          w0 += m0 * a1;
          w1 += m1 * a1;
          w2 += m2 * a1;
          z0 += r0 * a1;
          z1 += r1 * a1;
          z2 += r2 * a1;
        }
        {
          const F4 m0 = load(6), m1 = load(7), m2 = load(8);
          const F4 r0 = load(15), r1 = load(16), r2 = load(17);
          const F4 u = m0 * b0 + m1 * b1 + m2 * b2;
          const F4 v = r0 * b0 + r1 * b1 + r2 * b2;
          num += u * a2;
          dn_a1 += u * p2;
          dn_a2 += u * q2;
          s += v * a2;
          ds_a1 += v * p2;
          ds_a2 += v * q2;
          w0 += m0 * a2;
          w1 += m1 * a2;
          w2 += m2 * a2;
          z0 += r0 * a2;
          z1 += r1 * a2;
          z2 += r2 * a2;
        }
        const F4 dn_b1 = w0 * c0 + w1 * c1 + w2 * c2;
        const F4 dn_b2 = w0 * e0 + w1 * e1 + w2 * e2;
        const F4 ds_b1 = z0 * c0 + z1 * c1 + z2 * c2;
        const F4 ds_b2 = z0 * e0 + z1 * e1 + z2 * e2;
        const F4 d2 = one - s * s;  // |a x R b|^2
        const I4 degenerate = d2 < eps;  // lanes: -1 where clamped
        const F4 wgt = one / (degenerate ? eps : d2);
        const F4 nw = num * wgt;
        const F4 coupling = degenerate ? zero : nw * s;  // d/ds of 1/D; 0 where D is clamped
        const F4 g0 = dn_a1 + coupling * ds_a1;
        const F4 g1 = dn_a2 + coupling * ds_a2;
        const F4 g2 = dn_b1 + coupling * ds_b1;
        const F4 g3 = dn_b2 + coupling * ds_b2;
        degenerate_count -= degenerate;
        F4* st = scratch[(k - k0) / kLanes];
        st[0] = g0;
        st[1] = g1;
        st[2] = g2;
        st[3] = g3;
        st[4] = nw;
        st[5] = wgt;
        st[6] = nw * num;
      }
      for (int k = k0; k < k_end; k += kLanes) {
        const F4* st = scratch[(k - k0) / kLanes];
        const F4 g0 = st[0], g1 = st[1], g2 = st[2], g3 = st[3], nw = st[4], wgt = st[5];
        const F4 wg0 = wgt * g0, wg1 = wgt * g1, wg2 = wgt * g2, wg3 = wgt * g3;
        blk[0] += st[6];
        blk[2] += nw * g0;
        blk[3] += nw * g1;
        blk[4] += nw * g2;
        blk[5] += nw * g3;
        blk[6] += wg0 * g0;
        blk[7] += wg0 * g1;
        blk[8] += wg0 * g2;
        blk[9] += wg0 * g3;
        blk[10] += wg1 * g1;
        blk[11] += wg1 * g2;
        blk[12] += wg1 * g3;
        blk[13] += wg2 * g2;
        blk[14] += wg2 * g3;
        blk[15] += wg3 * g3;
      }
      for (int i = 0; i < kSums; ++i) {
        for (int l = 0; l < kLanes; ++l) acc[i] += static_cast<double>(blk[i][l]);
      }
      for (int l = 0; l < kLanes; ++l) degenerate_total += degenerate_count[l];
    }

    axis_detail::PassSums out;
    out.cost = acc[0];
    out.degenerate = static_cast<int>(degenerate_total);
    for (int i = 0; i < 4; ++i) out.half_gradient[i] = acc[2 + i];
    int idx = 6;
    for (int i = 0; i < 4; ++i) {
      for (int j = i; j < 4; ++j) {
        out.gauss_newton(i, j) = acc[idx];
        out.gauss_newton(j, i) = acc[idx];
        ++idx;
      }
    }
    return out;
  }

  // Heading mode: one pass with 5 parameters (a1, a2, b1, b2, delta) in earth coordinates.
  // A0 = R1 a, B0 = Rz(delta) R2 b, W = -R1 w1 + Rz R2 w2 (IMU1's earth frame); N = W . (A0 x B0),
  // s = A0 . B0, and d/d delta of Rz X is z x Rz X. The tangent derivatives are not formed one by
  // one: dN + c ds along R1 t is t . R1^T (B0 x W + c B0), along Rz R2 t it is
  // t . R2^T Rz^T (W x A0 + c A0) (c = N s w, the coupling), so only A0 and B0 are mapped per sample
  // (docs/axis-estimator.md). Same float lanes and weights as pass(); float block sums over 128
  // samples (kHeadingBlock), then double in a fixed order.
  axis_detail::PassSums pass_heading(const Vec3& a, const Tangent& ta, const Vec3& b, const Tangent& tb,
                                     const Eigen::Vector2d& heading) const {
    using axis_detail::F4;
    using axis_detail::I4;
    const auto f = [](double x) { return static_cast<float>(x); };
    const float a0 = f(a[0]), a1 = f(a[1]), a2 = f(a[2]);
    const float p0 = f(ta(0, 0)), p1 = f(ta(1, 0)), p2 = f(ta(2, 0));
    const float q0 = f(ta(0, 1)), q1 = f(ta(1, 1)), q2 = f(ta(2, 1));
    const float b0 = f(b[0]), b1 = f(b[1]), b2 = f(b[2]);
    const float c0 = f(tb(0, 0)), c1 = f(tb(1, 0)), c2 = f(tb(2, 0));
    const float e0 = f(tb(0, 1)), e1 = f(tb(1, 1)), e2 = f(tb(2, 1));
    const float cd = f(heading[0]), sd = f(heading[1]);
    const F4 eps = axis_detail::splat(f(params_.degenerate_sin_min * params_.degenerate_sin_min));
    const F4 one = axis_detail::splat(1.0f);
    const F4 zero = axis_detail::splat(0.0f);
    // Sums: 0 cost, 1..5 half gradient, 6..20 J^T J upper triangle.
    constexpr int kSums = 21;
    std::array<double, kSums> acc{};
    int64_t degenerate_total = 0;
    // Two loops per chunk of kChunk vectors: the first maps A0, B0, W and computes the weights and
    // ua, Rz^T ub, g4 into scratch; the second maps them back and accumulates. Same arithmetic as
    // one loop, but each loop body is short enough for the out-of-order window to overlap several
    // iterations of its long dependency chain (one fused loop was latency-bound: 5.4 vs 4.5 us).
    constexpr int kChunk = 8;
    F4 scratch[kChunk][10];  // per vector: ua (3), Rz^T ub (3), g4, N w, w, e^2
    for (int k0 = 0; k0 < kPadded; k0 += kHeadingBlock * kLanes) {
      std::array<F4, kSums> blk;
      for (auto& x : blk) x = zero;
      I4 degenerate_count = {0, 0, 0, 0};
      const int k_end = std::min(k0 + kHeadingBlock * kLanes, kPadded);
      for (int c0k = k0; c0k < k_end; c0k += kChunk * kLanes) {
        const int c_end = std::min(c0k + kChunk * kLanes, k_end);
        for (int k = c0k; k < c_end; k += kLanes) {
          // Aligned: columns_ is 64-byte aligned and kPadded a multiple of 4, so k is a 16-byte step.
          const auto load = [&](int c) { return axis_detail::load4_aligned(&columns_[c][k]); };
          // A0 = R1 a; B0 = Rz R2 b; W = Rz W2 - W1.
          const F4 ax = load(0) * a0 + load(1) * a1 + load(2) * a2;
          const F4 ay = load(3) * a0 + load(4) * a1 + load(5) * a2;
          const F4 az = load(6) * a0 + load(7) * a1 + load(8) * a2;
          const F4 bx2 = load(9) * b0 + load(10) * b1 + load(11) * b2;
          const F4 by2 = load(12) * b0 + load(13) * b1 + load(14) * b2;
          const F4 bz = load(15) * b0 + load(16) * b1 + load(17) * b2;
          const F4 bx = bx2 * cd - by2 * sd;
          const F4 by = bx2 * sd + by2 * cd;
          const F4 w2x = load(21), w2y = load(22);
          const F4 vx = w2x * cd - w2y * sd;  // Rz W2
          const F4 vy = w2x * sd + w2y * cd;
          const F4 wx = vx - load(18), wy = vy - load(19), wz = load(23) - load(20);
          // cr = A0 x B0, N = W . cr, s = A0 . B0
          const F4 cr0 = ay * bz - az * by;
          const F4 cr1 = az * bx - ax * bz;
          const F4 cr2 = ax * by - ay * bx;
          const F4 num = wx * cr0 + wy * cr1 + wz * cr2;
          const F4 s = ax * bx + ay * by + az * bz;
          const F4 d2 = one - s * s;
          const I4 degenerate = d2 < eps;
          const F4 wgt = one / (degenerate ? eps : d2);
          const F4 nw = num * wgt;
          const F4 coupling = degenerate ? zero : nw * s;
          // ua = B0 x W + c B0 (flexion side), ub = W x A0 + c A0 (pronation side)
          const F4 uax = by * wz - bz * wy + coupling * bx;
          const F4 uay = bz * wx - bx * wz + coupling * by;
          const F4 uaz = bx * wy - by * wx + coupling * bz;
          const F4 ubx = wy * az - wz * ay + coupling * ax;
          const F4 uby = wz * ax - wx * az + coupling * ay;
          const F4 ubz = wx * ay - wy * ax + coupling * az;
          // delta: z . (Rz W2 x cr) + z . (B0 x ub)
          const F4 g4 = vx * cr1 - vy * cr0 + bx * uby - by * ubx;
          const F4 rbx = ubx * cd + uby * sd;
          const F4 rby = uby * cd - ubx * sd;
          degenerate_count -= degenerate;
          F4* st = scratch[(k - c0k) / kLanes];
          st[0] = uax;
          st[1] = uay;
          st[2] = uaz;
          st[3] = rbx;
          st[4] = rby;
          st[5] = ubz;
          st[6] = g4;
          st[7] = nw;
          st[8] = wgt;
          st[9] = nw * num;
        }
        for (int k = c0k; k < c_end; k += kLanes) {
          const auto load = [&](int c) { return axis_detail::load4_aligned(&columns_[c][k]); };
          const F4* st = scratch[(k - c0k) / kLanes];
          const F4 uax = st[0], uay = st[1], uaz = st[2], rbx = st[3], rby = st[4], ubz = st[5];
          const F4 g4 = st[6], nw = st[7], wgt = st[8];
          // R1^T ua, then the flexion tangents
          const F4 va0 = load(0) * uax + load(3) * uay + load(6) * uaz;
          const F4 va1 = load(1) * uax + load(4) * uay + load(7) * uaz;
          const F4 va2 = load(2) * uax + load(5) * uay + load(8) * uaz;
          const F4 g0 = va0 * p0 + va1 * p1 + va2 * p2;
          const F4 g1 = va0 * q0 + va1 * q1 + va2 * q2;
          // R2^T Rz^T ub, then the pronation tangents
          const F4 vb0 = load(9) * rbx + load(12) * rby + load(15) * ubz;
          const F4 vb1 = load(10) * rbx + load(13) * rby + load(16) * ubz;
          const F4 vb2 = load(11) * rbx + load(14) * rby + load(17) * ubz;
          const F4 g2 = vb0 * c0 + vb1 * c1 + vb2 * c2;
          const F4 g3 = vb0 * e0 + vb1 * e1 + vb2 * e2;
          const F4 g[5] = {g0, g1, g2, g3, g4};
          blk[0] += st[9];
          int idx = 6;
          for (int i = 0; i < 5; ++i) {
            blk[1 + i] += nw * g[i];
            const F4 wg = wgt * g[i];
            for (int j = i; j < 5; ++j) blk[idx++] += wg * g[j];
          }
        }
      }
      for (int i = 0; i < kSums; ++i) {
        for (int l = 0; l < kLanes; ++l) acc[i] += static_cast<double>(blk[i][l]);
      }
      for (int l = 0; l < kLanes; ++l) degenerate_total += degenerate_count[l];
    }
    axis_detail::PassSums out;
    out.cost = acc[0];
    out.degenerate = static_cast<int>(degenerate_total);
    for (int i = 0; i < 5; ++i) out.half_gradient[i] = acc[1 + i];
    int idx = 6;
    for (int i = 0; i < 5; ++i) {
      for (int j = i; j < 5; ++j) {
        out.gauss_newton(i, j) = acc[idx];
        out.gauss_newton(j, i) = acc[idx];
        ++idx;
      }
    }
    return out;
  }

  axis_detail::PassSums any_pass(const Vec3& a, const Tangent& ta, const Vec3& b, const Tangent& tb,
                                 const Eigen::Vector2d& heading) const {
    if (estimating_heading()) return pass_heading(a, ta, b, tb, heading);
    return pass(a, ta, b, tb);
  }

  // e^2 of one stored sample at (a, b, delta), from the same float values the pass reads.
  double sample_cost(int slot, const Vec3& a, const Vec3& b, const Eigen::Vector2d& heading) const {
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
    if (estimating_heading()) {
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
    const double eps = params_.degenerate_sin_min * params_.degenerate_sin_min;
    return num * num / std::max(1.0 - sv * sv, eps);
  }

  double window_cost(const Vec3& a, const Vec3& b, const Eigen::Vector2d& heading) const {
    double total = 0.0;
    for (int k = 0; k < state_.count; ++k) total += sample_cost(k, a, b, heading);
    return total;
  }

  void track_costs(int slot, double sign) {
    for (int i = 0; i < state_.num_hypotheses; ++i) {
      Hypothesis& h = state_.hypotheses[i];
      if (!h.cost_tracked) continue;
      h.cost = std::max(h.cost + sign * sample_cost(slot, h.flexion, h.pronation, h.heading), 0.0);
    }
  }

  bool information_sufficient() const {
    const double floor_a = std::max(params_.min_information_rate_rad_s,
                                    params_.information_hold_fraction * state_.information_reference_flexion);
    const double floor_b = std::max(params_.min_information_rate_rad_s,
                                    params_.information_hold_fraction * state_.information_reference_pronation);
    return state_.information_flexion_rad_s >= floor_a && state_.information_pronation_rad_s >= floor_b;
  }

  // Reference information: set at convergence, raised by more informative windows, relaxed
  // linearly (arithmetic only, so bit-identical everywhere).
  void update_information_reference(bool just_converged) {
    double& ra = state_.information_reference_flexion;
    double& rb = state_.information_reference_pronation;
    if (just_converged) {
      ra = state_.information_flexion_rad_s;
      rb = state_.information_pronation_rad_s;
      return;
    }
    const double relax = 1.0 - 1.0 / static_cast<double>(std::max(params_.information_reference_steps, 1));
    ra = std::max(ra * relax, state_.information_flexion_rad_s);
    rb = std::max(rb * relax, state_.information_pronation_rad_s);
  }

  // H = L L^T for a symmetric 5x5 (lower triangle read), fixed loops: Eigen's LLT took its dynamic,
  // blocked triangular-solve path for the inverse below (about 5 k instructions per call, twice a
  // tick). False unless positive definite.
  static bool cholesky5(const Mat5& h, double (&l)[5][5]) {
    for (int j = 0; j < 5; ++j) {
      double d = h(j, j);
      for (int k = 0; k < j; ++k) d -= l[j][k] * l[j][k];
      if (!(d > 0.0) || !std::isfinite(d)) return false;
      l[j][j] = std::sqrt(d);
      for (int i = j + 1; i < 5; ++i) {
        double s = h(i, j);
        for (int k = 0; k < j; ++k) s -= l[i][k] * l[j][k];
        l[i][j] = s / l[j][j];
      }
    }
    return true;
  }

  // The diagonal of (J^T J)^-1 (all that the rates and std-devs use), with the heading row made
  // trivial when it is not estimated: (H^-1)_ii = sum_r (L^-1)_ri^2.
  bool covariance_unit(const Mat5& gn, Vec5& inv_diagonal) const {
    Mat5 m = gn;
    if (!estimating_heading()) {
      m.row(4).setZero();
      m.col(4).setZero();
      m(4, 4) = 1.0;
    }
    double l[5][5] = {};
    if (!cholesky5(m, l)) return false;
    double l_inv[5][5] = {};
    for (int i = 0; i < 5; ++i) {
      l_inv[i][i] = 1.0 / l[i][i];
      for (int r = i + 1; r < 5; ++r) {
        double s = 0.0;
        for (int k = i; k < r; ++k) s -= l[r][k] * l_inv[k][i];
        l_inv[r][i] = s / l[r][r];
      }
    }
    for (int i = 0; i < 5; ++i) {
      double s = 0.0;
      for (int r = i; r < 5; ++r) s += l_inv[r][i] * l_inv[r][i];
      inv_diagonal[i] = s;
    }
    return inv_diagonal.allFinite();
  }

  // Axis prior (heading mode, after convergence): cost w_a |a - a_p|^2 + w_b |b - b_p|^2 with the
  // prior's sign matched to the estimate; in the tangent coordinates its half gradient is
  // w T^T (a - a_p) and its half Hessian w I. Returns false (sums unchanged) when inactive.
  Vec3 signed_prior(const Vec3& prior, const Vec3& v) const { return prior.dot(v) < 0.0 ? Vec3(-prior) : prior; }
  double axis_prior_cost(const Vec3& a, const Vec3& b) const {
    return state_.prior_weight_flexion * (a - signed_prior(state_.prior_flexion, a)).squaredNorm() +
           state_.prior_weight_pronation * (b - signed_prior(state_.prior_pronation, b)).squaredNorm();
  }
  bool add_axis_prior(axis_detail::PassSums& sums, const Vec3& a, const Tangent& ta, const Vec3& b,
                      const Tangent& tb) const {
    if (!state_.prior_active || !estimating_heading()) return false;
    const Eigen::Vector2d ga = ta.transpose() * (a - signed_prior(state_.prior_flexion, a));
    const Eigen::Vector2d gb = tb.transpose() * (b - signed_prior(state_.prior_pronation, b));
    for (int i = 0; i < 2; ++i) {
      sums.half_gradient[i] += state_.prior_weight_flexion * ga[i];
      sums.half_gradient[2 + i] += state_.prior_weight_pronation * gb[i];
      sums.gauss_newton(i, i) += state_.prior_weight_flexion;
      sums.gauss_newton(2 + i, 2 + i) += state_.prior_weight_pronation;
    }
    return true;
  }

  // From convergence the prior's mean is the running mean of the accepted axes (a plain low pass
  // once that is longer than axis_prior_time_constant_s); after axis_prior_delay_s of updating
  // steps the prior joins the system, worth axis_prior_windows windows of the reference
  // information. The delay keeps the first window's bias (delta and the flexion axis trade off
  // while little motion has been seen) out of the prior.
  void update_axis_prior(const Vec3& a, const Vec3& b) {
    if (!estimating_heading() || !(params_.axis_prior_windows > 0.0)) return;
    if (!state_.prior_started) {
      state_.prior_started = true;
      state_.prior_active = false;
      state_.prior_steps = 0;
      state_.prior_flexion = a;
      state_.prior_pronation = b;
      return;
    }
    ++state_.prior_steps;
    const double dt = 1.0 / params_.sample_rate_hz;
    const double low_pass = dt / (std::max(params_.axis_prior_time_constant_s, 0.0) + dt);
    double beta = std::max(low_pass, 1.0 / static_cast<double>(state_.prior_steps + 1));
    if (state_.prior_active) {
      // The accepted axes are themselves pulled towards the prior (weight axis_prior_windows : 1),
      // so the mean moves (1 + axis_prior_windows) times faster to follow the window estimates
      // with axis_prior_time_constant_s.
      beta = std::min(1.0, (1.0 + params_.axis_prior_windows) * low_pass);
    }
    const Vec3 pa = signed_prior(state_.prior_flexion, a);
    const Vec3 pb = signed_prior(state_.prior_pronation, b);
    state_.prior_flexion = safe_unit(pa + beta * (a - pa), pa);
    state_.prior_pronation = safe_unit(pb + beta * (b - pb), pb);
    if (!state_.prior_active && static_cast<double>(state_.prior_steps) * dt >= params_.axis_prior_delay_s) {
      const double n = static_cast<double>(state_.count);
      const double ia = state_.information_reference_flexion;
      const double ib = state_.information_reference_pronation;
      state_.prior_active = true;
      state_.prior_weight_flexion = params_.axis_prior_windows * 2.0 * n * ia * ia;
      state_.prior_weight_pronation = params_.axis_prior_windows * 2.0 * n * ib * ib;
    }
  }

  // Per-sample information (J^T J / n): the inverse block trace is the variance per unit sigma^2.
  // The axes' rates come from the window alone (gn), delta's from the system with the axis prior
  // (gn_prior): given well-known axes, delta needs only its own direction to be excited.
  void information_rates(const Mat5& gn, const Mat5& gn_prior, double n) {
    state_.information_flexion_rad_s = 0.0;
    state_.information_pronation_rad_s = 0.0;
    state_.information_heading_rad_s = 0.0;
    Vec5 inv = Vec5::Ones();
    const bool ok = covariance_unit(gn, inv);
    if (ok) {
      const double ta = inv[0] + inv[1];
      const double tb = inv[2] + inv[3];
      if (ta > 0.0) state_.information_flexion_rad_s = std::sqrt(1.0 / (n * ta));
      if (tb > 0.0) state_.information_pronation_rad_s = std::sqrt(1.0 / (n * tb));
    }
    if (estimating_heading()) {
      // Without an active prior gn_prior is gn: no second factorisation. With it only the last
      // diagonal element of the inverse is needed: for H = L L^T, (H^-1)_44 = 1 / L_44^2.
      double vd = ok ? inv[4] : 0.0;
      if (state_.prior_active) {
        double l[5][5] = {};
        const bool factored = cholesky5(gn_prior, l);
        const double l44 = l[4][4];
        vd = (factored && l44 > 0.0 && std::isfinite(l44)) ? 1.0 / (l44 * l44) : 0.0;
      }
      if (vd > 0.0 && std::isfinite(vd)) state_.information_heading_rad_s = std::sqrt(1.0 / (n * vd));
    }
    state_.heading_observable =
        estimating_heading() && state_.information_heading_rad_s >= params_.min_heading_information_rad_s;
  }

  void store_system(Hypothesis& h, const axis_detail::PassSums& sums, const Tangent& ta, const Tangent& tb) {
    h.cost = sums.cost;
    h.cost_tracked = true;
    h.gauss_newton = sums.gauss_newton;
    h.half_gradient = sums.half_gradient;
    h.flexion_tangent = ta;
    h.pronation_tangent = tb;
    h.has_system = true;
    h.has_candidate = false;
    h.degenerate = false;
  }

  // LM: (H + lambda diag'(H)) delta = -J^T e, diag' floored so an unexcited direction is still damped.
  // The heading is held (its step forced to 0) unless estimated and observable, or not yet
  // converged: during the search and until convergence there is no estimate to protect, and a
  // heading held where it is weakly observable keeps a start in a wrong minimum (axes > 15 deg off).
  bool heading_free() const {
    return estimating_heading() && (state_.heading_observable || !state_.converged);
  }

  void propose(Hypothesis& h) {
    const Mat5& hm = h.gauss_newton;
    const double max_diag = hm.diagonal().maxCoeff();
    if (!(max_diag > 0.0) || !std::isfinite(max_diag)) return;
    Mat5 damped = hm;
    Vec5 rhs = -h.half_gradient;
    for (int i = 0; i < 5; ++i) {
      const double d = std::max(hm(i, i), 1e-6 * max_diag);
      damped(i, i) += h.lambda * d;
    }
    if (!heading_free()) {
      damped.row(4).setZero();
      damped.col(4).setZero();
      damped(4, 4) = 1.0;
      rhs[4] = 0.0;
    }
    const Eigen::LLT<Mat5> llt(damped);
    if (llt.info() != Eigen::Success) {
      h.lambda = std::min(h.lambda * params_.lm_lambda_up, params_.lm_lambda_max);
      return;
    }
    const Vec5 delta = llt.solve(rhs);
    if (!delta.allFinite()) return;
    set_candidate(h, delta);
  }

  void set_candidate(Hypothesis& h, const Vec5& delta) {
    Eigen::Vector2d da = delta.segment<2>(0);
    Eigen::Vector2d db = delta.segment<2>(2);
    const double dd = std::clamp(delta[4], -params_.max_step_rad, params_.max_step_rad);
    h.candidate_heading = heading_free() ? axis_detail::rotate_heading(h.heading, dd) : h.heading;
    const double la = da.norm();
    const double lb = db.norm();
    if (la > params_.max_step_rad) da *= params_.max_step_rad / la;
    if (lb > params_.max_step_rad) db *= params_.max_step_rad / lb;
    h.candidate_flexion = axis_detail::retract(h.flexion, h.flexion_tangent, da);
    h.candidate_pronation = axis_detail::retract(h.pronation, h.pronation_tangent, db);
    h.has_candidate = true;
  }

  // Seed method: fixed step along the negative gradient of the mean cost J / n, always taken.
  double gradient_step(Hypothesis& h, double n) {
    const Vec5 delta = -params_.gd_step_size_s2 * (2.0 / n) * h.half_gradient;
    if (!delta.allFinite()) return 0.0;
    set_candidate(h, delta);
    const double moved = std::max(axis_detail::axis_sine(h.flexion, h.candidate_flexion),
                                  axis_detail::axis_sine(h.pronation, h.candidate_pronation));
    h.flexion = h.candidate_flexion;
    h.pronation = h.candidate_pronation;
    h.heading = h.candidate_heading;
    h.has_candidate = false;
    h.cost_tracked = false;
    return moved;
  }

  // Choose the hypothesis to show, update the quality figures and the convergence rule.
  void publish(int stepped, double moved_rad, bool updated) {
    const double n = static_cast<double>(state_.count);
    if (state_.searching || state_.num_hypotheses > 1) {
      int best = 0;
      double best_cost = -1.0;
      for (int i = 0; i < state_.num_hypotheses; ++i) {
        const Hypothesis& h = state_.hypotheses[i];
        if (h.steps == 0) continue;
        // A degenerate start has an artificially small (clamped) cost: never prefer it.
        const double cost = h.degenerate ? 1e300 : h.cost;
        if (best_cost < 0.0 || cost < best_cost) {
          best_cost = cost;
          best = i;
        }
      }
      state_.best = best;
      if (!state_.searching) {
        // Search over: keep only the winner.
        state_.hypotheses[0] = state_.hypotheses[best];
        state_.num_hypotheses = 1;
        state_.best = 0;
        stepped = (stepped == best) ? 0 : -1;
      }
    }
    const Hypothesis& h = state_.hypotheses[state_.best];
    state_.has_estimate = true;
    state_.flexion_axis = h.flexion;
    state_.pronation_axis = h.pronation;
    state_.heading = h.heading;
    const double rms_rate = std::sqrt(std::max(state_.mean_square_rate, 0.0));
    state_.rms_residual_rad_s = std::sqrt(std::max(h.cost, 0.0) / n);
    state_.residual_ratio = rms_rate > 0.0 ? state_.rms_residual_rad_s / rms_rate : 1.0;
    if (h.has_system && (stepped == state_.best)) {
      // Formal covariance sigma^2 (J^T J)^-1 with sigma^2 = J / (n - 4).
      Vec5 inv = Vec5::Ones();
      if (covariance_unit(h.gauss_newton, inv)) {
        const double dof = estimating_heading() ? 5.0 : 4.0;
        const double sigma2 = std::max(h.cost, 0.0) / std::max(n - dof, 1.0);
        const double va = sigma2 * (inv[0] + inv[1]);
        const double vb = sigma2 * (inv[2] + inv[3]);
        const double vd = sigma2 * inv[4];
        if (std::isfinite(va) && std::isfinite(vb) && std::isfinite(vd)) {
          state_.flexion_std_deg = std::sqrt(std::max(va, 0.0)) * kDegPerRad;
          state_.pronation_std_deg = std::sqrt(std::max(vb, 0.0)) * kDegPerRad;
          if (estimating_heading()) state_.heading_std_deg = std::sqrt(std::max(vd, 0.0)) * kDegPerRad;
        }
      }
    }
    update_heading_output();
    if (state_.searching || stepped != state_.best) return;
    ++state_.steps_since_search;
    const bool good = state_.flexion_std_deg < params_.converged_std_deg &&
                      state_.pronation_std_deg < params_.converged_std_deg &&
                      state_.residual_ratio < params_.converged_residual_ratio_max &&
                      (!updated || moved_rad * kDegPerRad < params_.converged_step_deg) &&
                      (!estimating_heading() || state_.moving_count >= heading_converge_moving_samples());
    state_.converged_run = good ? state_.converged_run + 1 : 0;
    const bool was_converged = state_.converged;
    if (state_.converged_run >= params_.converged_hold_steps) state_.converged = true;
    if (state_.converged && updated) update_information_reference(!was_converged);
    if (state_.converged && updated) update_axis_prior(h.flexion, h.pronation);
    // Release with hysteresis: clearly bad fit or uncertainty while updating.
    if (state_.converged && (state_.flexion_std_deg > 2.0 * params_.converged_std_deg ||
                             state_.pronation_std_deg > 2.0 * params_.converged_std_deg ||
                             state_.residual_ratio > 2.0 * params_.converged_residual_ratio_max)) {
      state_.converged = false;
      state_.converged_run = 0;
    }
    if (!state_.converged && state_.steps_since_search >= params_.restart_after_steps) start_search(true);
  }

  // Low-pass of the window heading (first order, alpha = dt / (tau + dt), on the unit circle), only
  // while observable; snaps on a jump of more than heading_snap_deg (start-up ambiguity resolved,
  // restart).
  void update_heading_output() {
    if (!estimating_heading()) return;
    if (!state_.heading_observable) {
      state_.heading_rating = 0.0;
      return;
    }
    const double dt = 1.0 / params_.sample_rate_hz;
    const double alpha = dt / (params_.heading_time_constant_s + dt);
    Eigen::Vector2d& out = state_.heading_output;
    if (!state_.heading_output_valid || out.dot(state_.heading) < snap_cos_) {
      out = state_.heading;
      state_.heading_output_valid = true;
    } else {
      const Eigen::Vector2d mixed = out + alpha * (state_.heading - out);
      const double norm = mixed.norm();
      if (norm > 1e-9) out = mixed / norm;
    }
    const double info_part = std::min(1.0, state_.information_heading_rad_s / (2.0 * params_.min_heading_information_rad_s));
    const double std_part = std::max(0.0, 1.0 - state_.heading_std_deg / 2.0);
    state_.heading_rating = info_part * std_part;
  }

  Params params_;
  double snap_cos_ = 0.0;  // cos(heading_snap_deg), computed once
  State state_;
  // Per-sample window, float, one array per entry. Fixed heading: M (9, row-major), R(1<-2) (9).
  // Estimated heading: R1 (9), R2 (9), R1 w1 (3), R2 w2 (3).
  alignas(64) std::array<std::array<float, kPadded>, 24> columns_{};
  std::array<Rates, kWindow> rate_counts_upper_{};
  std::array<Rates, kWindow> rate_counts_fore_{};
  std::array<uint8_t, kWindow> moving_{};
};

}  // namespace elbowcal
