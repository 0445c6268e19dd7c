// How the joint-axis estimator moves: the hypotheses of the multi-start search, Levenberg-Marquardt
// stepping on the window's Gauss-Newton system, the axis prior (estimated heading), the low pass of
// the published heading and the convergence rule. Knows nothing of the window's storage: it takes
// the pass sums the estimator computed at the point it asked for. Nothing allocated.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>

#include "elbowcal/axis_estimator_params.hpp"
#include "elbowcal/axis_kernels.hpp"
#include "elbowcal/axis_math.hpp"
#include "elbowcal/axis_window.hpp"
#include "elbowcal/tracker_types.hpp"
#include "elbowcal/types.hpp"

namespace elbowcal {

/// Outcome of one step().
struct AxisStepReport {
  bool updated = false;                 ///< the estimate moved on this tick
  HoldReason hold = HoldReason::none;   ///< why not, when !updated (none when updated)
  double cost_per_sample = 0.0;         ///< J / n at the current estimate [rad^2/s^2] (0 if no pass)
  int hypothesis = -1;                  ///< index of the start that was stepped (-1: none)
};

namespace axis_detail {

constexpr int kMaxStarts = 18;  ///< 9 axis pairs x 2 heading starts

/// One start of the search: the accepted pair, its pending LM candidate and its linear system.
struct Hypothesis {
  Vec3 flexion = Vec3::UnitX();                                  ///< accepted flexion axis (IMU1), unit
  Vec3 pronation = Vec3::UnitY();                                ///< accepted pronation axis (IMU2), unit
  Vec3 candidate_flexion = Vec3::UnitX();                        ///< proposed flexion axis, unit
  Vec3 candidate_pronation = Vec3::UnitY();                      ///< proposed pronation axis, unit
  Eigen::Vector2d heading = Eigen::Vector2d::UnitX();            ///< accepted (cos delta, sin delta)
  Eigen::Vector2d candidate_heading = Eigen::Vector2d::UnitX();  ///< proposed (cos delta, sin delta)
  bool has_candidate = false;  ///< a proposed step waits to be evaluated
  bool has_system = false;     ///< gauss_newton / half_gradient are those of the accepted pair
  bool degenerate = false;     ///< most samples degenerate at the accepted pair
  bool cost_tracked = false;   ///< cost is J at the accepted pair on the current window (push keeps it)
  bool relinearise = false;    ///< the last candidate was rejected
  double cost = 0.0;           ///< J at the accepted pair on the latest window it was evaluated on [rad^2/s^2]
  double lambda = 1e-2;        ///< LM damping relative to diag(J^T J) [1]; lm_lambda_initial
  Mat5 gauss_newton = Mat5::Zero();     ///< J^T J at the accepted pair (with the prior) [rad^2/s^2 / rad^2]
  Vec5 half_gradient = Vec5::Zero();    ///< J^T e at the accepted pair (with the prior) [rad^2/s^2 / rad]
  Tangent flexion_tangent = Tangent::Zero();    ///< tangent basis the system is expressed in
  Tangent pronation_tangent = Tangent::Zero();  ///< the same for the pronation axis
  int steps = 0;               ///< steps given to this start [steps]
};

/// What one step evaluated: the hypothesis, the point (its candidate, or the accepted pair), the
/// pass sums there, and the window figures the publishing needs.
struct StepEvaluation {
  int index = -1;                                  ///< hypothesis stepped
  bool candidate = false;                          ///< the point is the hypothesis's candidate
  Vec3 flexion = Vec3::UnitX();                    ///< evaluated flexion axis, unit
  Vec3 pronation = Vec3::UnitY();                  ///< evaluated pronation axis, unit
  Eigen::Vector2d heading = Eigen::Vector2d::UnitX();  ///< evaluated (cos delta, sin delta)
  Tangent flexion_tangent = Tangent::Zero();       ///< tangent basis at flexion
  Tangent pronation_tangent = Tangent::Zero();     ///< tangent basis at pronation
  PassSums window;                                 ///< the window's sums at the point
  PassSums system;                                 ///< window plus the axis prior (when active)
  bool prior = false;                              ///< the axis prior is in system
  double accepted_cost = 0.0;                      ///< J at the accepted pair [rad^2/s^2]
  double samples = 0.0;                            ///< n, samples in the window [samples]
  double mean_square_rate = 0.0;                   ///< window mean of |w_r|^2 [rad^2/s^2]
  int moving_samples = 0;                          ///< moving samples in the window [samples]
  bool degenerate = false;                         ///< too many degenerate samples at the point
  bool informed = true;                            ///< the information gate passed
};

/// Published estimate and the state of the search, the prior and the convergence rule.
struct AxisPolicyState {
  uint64_t steps_total = 0;  ///< steps taken (passes) [steps]; default 0
  uint64_t restarts = 0;     ///< searches restarted from the estimate [1]; default 0
  Eigen::Vector2d heading = Eigen::Vector2d::UnitX();         ///< shown hypothesis's (cos, sin) delta
  Eigen::Vector2d heading_output = Eigen::Vector2d::UnitX();  ///< low-pass filtered (cos, sin) delta
  bool heading_output_valid = false;  ///< heading_output has been set once
  double heading_std_deg = 180.0;     ///< formal 1-sigma of delta [deg]; default 180
  double heading_rating = 0.0;        ///< 0..1 (see JointAxisEstimator::heading_rating) [1]; 0
  bool prior_started = false;          ///< the prior mean is tracked (since convergence)
  bool prior_active = false;           ///< the axis prior is in the system
  int prior_steps = 0;                 ///< updating steps since the mean started [steps]
  Vec3 prior_flexion = Vec3::UnitX();  ///< prior mean (sign follows the estimate), unit
  Vec3 prior_pronation = Vec3::UnitY();
  double prior_weight_flexion = 0.0;   ///< prior precision per tangent direction [rad^2/s^2]
  double prior_weight_pronation = 0.0;
  std::array<Hypothesis, kMaxStarts> hypotheses{};
  int num_hypotheses = 1;      ///< hypotheses in use [1]; default 1
  int round_robin = 0;         ///< next hypothesis to step while searching [index]
  int prune_rounds = 0;        ///< search: prunings so far (see search_prune_steps) [1]
  int best = 0;                ///< hypothesis shown [index]
  bool searching = true;       ///< multi-start search running
  int degenerate_ticks = 0;    ///< consecutive degenerate holds [ticks]
  int steps_since_search = 0;  ///< steps of the shown hypothesis since the search ended [steps]
  bool has_estimate = false;   ///< at least one step was taken
  Vec3 flexion_axis = Vec3::UnitX();    ///< published flexion axis (IMU1), unit
  Vec3 pronation_axis = Vec3::UnitY();  ///< published pronation axis (IMU2), unit
  double rms_residual_rad_s = 0.0;      ///< RMS residual at the estimate [rad/s]; default 0
  double residual_ratio = 1.0;          ///< RMS residual / RMS |w_r| [1]; default 1
  double flexion_std_deg = 180.0;       ///< formal 1-sigma of the flexion axis [deg]; default 180
  double pronation_std_deg = 180.0;     ///< formal 1-sigma of the pronation axis [deg]; default 180
  int converged_run = 0;                ///< consecutive steps meeting the rule [steps]
  bool converged = false;               ///< see JointAxisEstimatorParams::converged_*
  /// Input of the coming steps: an independent source agrees with delta (set_heading_corroborated).
  bool heading_corroborated = false;
  /// Input of the coming steps: the sensors sit rigidly on their segments (set_rigid_mounts).
  bool rigid_mounts = false;
  HoldReason last_hold = HoldReason::window_filling;  ///< reason of the last hold
};

/// Values derived once from the parameters.
struct AxisPolicyCoefficients {
  double heading_snap_cos = 1.0;  ///< cos(heading_snap_deg) [1]
  /// Moving samples a heading window needs before convergence: heading_converge_min_moving_samples,
  /// capped at 4/5 of the capacity so that every window size can converge [samples].
  int heading_converge_moving_samples = 0;
  /// The same while delta is corroborated (heading_corroborated_min_moving_samples, capped alike).
  int heading_corroborated_moving_samples = 0;
};

class AxisStepPolicy {
 public:
  using Params = JointAxisEstimatorParams;

  /// params already sanitised; window_samples the window's capacity.
  AxisStepPolicy(const Params& params, int window_samples) : params_(params) {
    // A plain cosine series (the threshold must be the same bits on every host; |x| <= pi).
    const double x = params_.heading_snap_deg * kRadPerDeg;
    double term = 1.0;
    coefficients_.heading_snap_cos = 1.0;
    for (int k = 1; k <= 12; ++k) {
      term *= -x * x / static_cast<double>((2 * k - 1) * (2 * k));
      coefficients_.heading_snap_cos += term;
    }
    coefficients_.heading_converge_moving_samples =
        std::min(params_.heading_converge_min_moving_samples, window_samples * 4 / 5);
    coefficients_.heading_corroborated_moving_samples =
        std::min(params_.heading_corroborated_min_moving_samples, coefficients_.heading_converge_moving_samples);
  }

  const Params& params() const { return params_; }
  const AxisPolicyState& state() const { return state_; }
  const AxisInformation& information() const { return information_; }
  bool estimating_heading() const { return params_.heading_mode == AxisHeadingMode::estimated; }
  Hypothesis& hypothesis(int index) { return state_.hypotheses[index]; }

  /// Heading estimated: an independent source (the magnetometers) agrees with delta now, so that
  /// fewer moving samples suffice for convergence (heading_corroborated_min_moving_samples).
  void set_heading_corroborated(bool corroborated) { state_.heading_corroborated = corroborated; }

  /// The sensors sit rigidly on their segments (no wobble measured), so that a residual the joint
  /// model cannot fit widens the std-dev gate (converged_std_misfit_ratio). Default false: strict.
  void set_rigid_mounts(bool rigid) { state_.rigid_mounts = rigid; }

  /// Forget the estimate; the next motion starts a new multi-start search.
  void reset() {
    state_ = AxisPolicyState{};
    information_ = AxisInformation{};
    start_search(false);
  }

  /// Restart the optimisation from one given pair (no multi-start search).
  void start_from(const Vec3& flexion_axis_guess, const Vec3& pronation_axis_guess, double heading_rad) {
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

  /// Keep every tracked hypothesis's cost current as a sample enters (sign +1) or leaves (-1);
  /// sample_cost(a, b, heading) is that sample's e^2.
  template <class SampleCost>
  void track_costs(double sign, const SampleCost& sample_cost) {
    for (int i = 0; i < state_.num_hypotheses; ++i) {
      Hypothesis& h = state_.hypotheses[i];
      if (!h.cost_tracked) continue;
      h.cost = std::max(h.cost + sign * sample_cost(h.flexion, h.pronation, h.heading), 0.0);
    }
  }

  AxisStepReport hold(AxisStepReport& r, HoldReason why) {
    r.updated = false;
    r.hold = why;
    state_.last_hold = why;
    if (why == HoldReason::at_rest || why == HoldReason::low_excitation || why == HoldReason::window_filling ||
        why == HoldReason::degenerate_axes) {
      information_.heading_observable = false;  // delta held at its last value
      state_.heading_rating = 0.0;
    }
    return r;
  }

  /// Choose the hypothesis to step (round robin while searching) and the point to evaluate: its
  /// candidate when it has one, else the accepted pair.
  void select(StepEvaluation& ev, AxisStepReport& report) {
    int index = state_.best;
    if (state_.searching) {
      index = state_.round_robin;
      state_.round_robin = (state_.round_robin + 1) % state_.num_hypotheses;
    }
    const Hypothesis& h = state_.hypotheses[index];
    report.hypothesis = index;
    ev.index = index;
    ev.candidate = h.has_candidate;
    ev.flexion = ev.candidate ? h.candidate_flexion : h.flexion;
    ev.pronation = ev.candidate ? h.candidate_pronation : h.pronation;
    ev.heading = ev.candidate ? h.candidate_heading : h.heading;
    ev.flexion_tangent = tangent_basis(ev.flexion);
    ev.pronation_tangent = tangent_basis(ev.pronation);
  }

  /// After the pass (ev.window, ev.accepted_cost and the window figures set): count the step, hold
  /// on a degenerate accepted pair, add the axis prior, evaluate the information and its gate.
  /// False when the step ends in a hold (report filled).
  bool assess(StepEvaluation& ev, AxisStepReport& report) {
    Hypothesis& h = state_.hypotheses[ev.index];
    const double n = ev.samples;
    ++h.steps;
    ++state_.steps_total;
    ev.degenerate = static_cast<double>(ev.window.degenerate) > params_.degenerate_fraction_max * n;
    if (ev.degenerate && !ev.candidate) {
      h.cost = ev.window.cost;
      h.cost_tracked = true;
      h.has_system = false;
      h.degenerate = true;
      finish_search_if_done();
      if (++state_.degenerate_ticks >= params_.restart_after_degenerate_ticks) start_search(true);
      report.cost_per_sample = ev.window.cost / n;
      hold(report, HoldReason::degenerate_axes);
      return false;
    }
    state_.degenerate_ticks = 0;
    // Heading mode, once converged: the axis prior joins the system (not the window cost h.cost,
    // which push() keeps current); the axes' information gates use the window alone.
    ev.system = ev.window;
    ev.prior = add_axis_prior(ev.system, ev.flexion, ev.flexion_tangent, ev.pronation, ev.pronation_tangent);
    information_.evaluate(ev.window.gauss_newton, ev.system.gauss_newton, n, state_.prior_active, params_);
    ev.informed = !state_.converged || information_.sufficient(params_);
    return true;
  }

  /// Levenberg-Marquardt: a candidate is accepted only if it lowers the cost (with the prior), else
  /// rejected with more damping; at the accepted pair the next candidate is proposed. Returns the
  /// hold reason when the estimate did not move (report.updated false); sets moved_rad.
  HoldReason levenberg_marquardt(const StepEvaluation& ev, AxisStepReport& report, double& moved_rad) {
    Hypothesis& h = state_.hypotheses[ev.index];
    HoldReason reason = HoldReason::none;
    moved_rad = 0.0;
    if (ev.candidate) {
      const double candidate_total =
          ev.window.cost + (ev.prior ? axis_prior_cost(ev.flexion, ev.pronation) : 0.0);
      const double accepted_total = ev.accepted_cost + (ev.prior ? axis_prior_cost(h.flexion, h.pronation) : 0.0);
      if (!ev.degenerate && ev.informed && candidate_total <= accepted_total) {
        moved_rad = std::max(axis_sine(h.flexion, ev.flexion), axis_sine(h.pronation, ev.pronation));
        h.flexion = ev.flexion;
        h.pronation = ev.pronation;
        h.heading = ev.heading;
        store_system(h, ev);
        h.lambda = std::max(h.lambda * params_.lm_lambda_down, params_.lm_lambda_min);
        report.updated = true;
      } else {
        // Rejected: keep the accepted pair, damp harder and re-linearise there on the next tick.
        h.cost = ev.accepted_cost;
        h.cost_tracked = true;
        h.lambda = std::min(h.lambda * params_.lm_lambda_up, params_.lm_lambda_max);
        h.has_candidate = false;
        h.has_system = false;
        h.relinearise = true;
        reason = ev.degenerate ? HoldReason::degenerate_axes
                               : (ev.informed ? HoldReason::step_rejected : HoldReason::low_excitation);
      }
    } else {
      // Fresh linearisation at the accepted pair: the first one of a start counts as an update
      // (the estimate and its quality now exist), the one after a rejection does not.
      store_system(h, ev);
      if (!ev.informed) {
        reason = HoldReason::low_excitation;
        h.relinearise = true;
      } else if (h.relinearise) {
        reason = HoldReason::step_rejected;
        h.relinearise = false;
      } else {
        report.updated = true;
        h.relinearise = false;
      }
    }
    if (h.has_system && !ev.informed) {
      // Not enough information at the accepted pair: keep it, re-linearise next tick.
      h.has_system = false;
    } else if (h.has_system) {
      propose(h);
    }
    return reason;
  }

  /// End of a step: search bookkeeping, the published estimate and the convergence rule.
  AxisStepReport finish_step(const StepEvaluation& ev, AxisStepReport& report, HoldReason reason, double moved_rad) {
    report.cost_per_sample = state_.hypotheses[ev.index].cost / ev.samples;
    finish_search_if_done();
    publish(ev, ev.index, moved_rad, report.updated);
    if (report.updated) return report;
    return hold(report, reason);
  }

  /// The evaluated point's system becomes h's (h's pair must be the evaluated one).
  void store_system(Hypothesis& h, const StepEvaluation& ev) {
    h.cost = ev.system.cost;
    h.cost_tracked = true;
    h.gauss_newton = ev.system.gauss_newton;
    h.half_gradient = ev.system.half_gradient;
    h.flexion_tangent = ev.flexion_tangent;
    h.pronation_tangent = ev.pronation_tangent;
    h.has_system = true;
    h.has_candidate = false;
    h.degenerate = false;
  }

  /// The heading is held (its step forced to 0) unless estimated and observable, or not yet
  /// converged: during the search and until convergence there is no estimate to protect, and a
  /// heading held where it is weakly observable keeps a start in a wrong minimum (axes > 15 deg off).
  bool heading_free() const {
    return estimating_heading() && (information_.heading_observable || !state_.converged);
  }

  /// h's candidate from a tangent step (a1, a2, b1, b2, delta), each axis's part and delta's
  /// clamped to max_step_rad.
  void set_candidate(Hypothesis& h, const Vec5& delta) const {
    Eigen::Vector2d da = delta.segment<2>(0);
    Eigen::Vector2d db = delta.segment<2>(2);
    const double dd = std::clamp(delta[4], -params_.max_step_rad, params_.max_step_rad);
    h.candidate_heading = heading_free() ? rotate_heading(h.heading, dd) : h.heading;
    const double la = da.norm();
    const double lb = db.norm();
    if (la > params_.max_step_rad) da *= params_.max_step_rad / la;
    if (lb > params_.max_step_rad) db *= params_.max_step_rad / lb;
    h.candidate_flexion = retract(h.flexion, h.flexion_tangent, da);
    h.candidate_pronation = retract(h.pronation, h.pronation_tangent, db);
    h.has_candidate = true;
  }

 private:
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
      start_pair(k / params_.num_heading_starts, a, b);
      // Heading starts 0 and pi: (cos, sin) = (1, 0) and (-1, 0).
      const double c = (k % params_.num_heading_starts) == 0 ? 1.0 : -1.0;
      init_hypothesis(state_.hypotheses[i], a, b, Eigen::Vector2d(c, 0.0));
    }
    state_.num_hypotheses = n;
    state_.round_robin = 0;
    state_.prune_rounds = 0;
    state_.best = 0;
    state_.searching = n > 1;
    state_.degenerate_ticks = 0;
    clear_convergence();
  }

  void finish_search_if_done() {
    if (!state_.searching) return;
    int fewest = params_.search_steps;
    for (int i = 0; i < state_.num_hypotheses; ++i) fewest = std::min(fewest, state_.hypotheses[i].steps);
    const int prune_at = (state_.prune_rounds + 1) * params_.search_prune_steps;
    if (params_.search_prune_steps > 0 && fewest >= prune_at && fewest < params_.search_steps) prune_search();
    if (fewest < params_.search_steps && state_.num_hypotheses > 1) return;
    state_.searching = false;
    state_.steps_since_search = 0;
  }

  // Keep the lowest-cost third of the starts (rounded up; a degenerate one counts as the worst), in
  // their order, so that the rest of the search steps the promising ones more often.
  void prune_search() {
    ++state_.prune_rounds;
    const int n = state_.num_hypotheses;
    const int keep = (n + 2) / 3;
    std::array<double, kMaxStarts> costs{};
    for (int i = 0; i < n; ++i) costs[i] = state_.hypotheses[i].degenerate ? 1e300 : state_.hypotheses[i].cost;
    int kept = 0;
    for (int i = 0; i < n; ++i) {
      // Rank of i: the starts cheaper than it, ties broken by index (deterministic).
      int rank = 0;
      for (int j = 0; j < n; ++j) rank += (costs[j] < costs[i] || (costs[j] == costs[i] && j < i)) ? 1 : 0;
      if (rank < keep) state_.hypotheses[kept++] = state_.hypotheses[i];
    }
    state_.num_hypotheses = kept;
    state_.round_robin = 0;
    state_.best = 0;
  }

  // Axis prior (heading mode, after convergence): cost w_a |a - a_p|^2 + w_b |b - b_p|^2 with the
  // prior's sign matched to the estimate; in the tangent coordinates its half gradient is
  // w T^T (a - a_p) and its half Hessian w I. Returns false (sums unchanged) when inactive.
  static Vec3 signed_prior(const Vec3& prior, const Vec3& v) { return prior.dot(v) < 0.0 ? Vec3(-prior) : prior; }
  double axis_prior_cost(const Vec3& a, const Vec3& b) const {
    return state_.prior_weight_flexion * (a - signed_prior(state_.prior_flexion, a)).squaredNorm() +
           state_.prior_weight_pronation * (b - signed_prior(state_.prior_pronation, b)).squaredNorm();
  }
  bool add_axis_prior(PassSums& sums, const Vec3& a, const Tangent& ta, const Vec3& b, const Tangent& tb) const {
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
  void update_axis_prior(const Vec3& a, const Vec3& b, double n) {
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
      const double ia = information_.reference_flexion_rad_s;
      const double ib = information_.reference_pronation_rad_s;
      state_.prior_active = true;
      state_.prior_weight_flexion = params_.axis_prior_windows * 2.0 * n * ia * ia;
      state_.prior_weight_pronation = params_.axis_prior_windows * 2.0 * n * ib * ib;
    }
  }

  // LM: (H + lambda diag'(H)) delta = -J^T e, diag' floored so an unexcited direction is still damped.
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

  // Choose the hypothesis to show; when the search is over keep only the winner. Returns the index
  // the stepped hypothesis has afterwards (-1 when it was dropped).
  int choose_shown(int stepped) {
    if (!state_.searching && state_.num_hypotheses <= 1) return stepped;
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
    if (state_.searching) return stepped;
    state_.hypotheses[0] = state_.hypotheses[best];
    state_.num_hypotheses = 1;
    state_.best = 0;
    return (stepped == best) ? 0 : -1;
  }

  // Formal covariance sigma^2 (J^T J)^-1 with sigma^2 = J / (n - dof).
  void update_std_devs(const Hypothesis& h, double n) {
    Vec5 inv = Vec5::Ones();
    if (!inverse_diagonal(h.gauss_newton, estimating_heading(), inv)) return;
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

  // Publish the shown hypothesis, update the quality figures and the convergence rule.
  void publish(const StepEvaluation& ev, int stepped, double moved_rad, bool updated) {
    const double n = ev.samples;
    stepped = choose_shown(stepped);
    const Hypothesis& h = state_.hypotheses[state_.best];
    state_.has_estimate = true;
    state_.flexion_axis = h.flexion;
    state_.pronation_axis = h.pronation;
    state_.heading = h.heading;
    const double rms_rate = std::sqrt(std::max(ev.mean_square_rate, 0.0));
    state_.rms_residual_rad_s = std::sqrt(std::max(h.cost, 0.0) / n);
    state_.residual_ratio = rms_rate > 0.0 ? state_.rms_residual_rad_s / rms_rate : 1.0;
    if (h.has_system && (stepped == state_.best)) update_std_devs(h, n);
    update_heading_output();
    if (state_.searching || stepped != state_.best) return;
    ++state_.steps_since_search;
    const double std_gate_deg = converged_std_gate_deg();
    const bool stable = state_.flexion_std_deg < std_gate_deg && state_.pronation_std_deg < std_gate_deg &&
                        state_.residual_ratio < params_.converged_residual_ratio_max &&
                        (!updated || moved_rad * kDegPerRad < params_.converged_step_deg);
    const bool enough_motion = !estimating_heading() || ev.moving_samples >= heading_moving_samples_needed();
    state_.converged_run = stable ? state_.converged_run + 1 : 0;
    const bool was_converged = state_.converged;
    if (state_.converged_run >= params_.converged_hold_steps && enough_motion) state_.converged = true;
    if (state_.converged && updated) information_.update_reference(!was_converged, params_);
    if (state_.converged && updated) update_axis_prior(h.flexion, h.pronation, n);
    // Release with hysteresis: clearly bad fit or uncertainty while updating.
    if (state_.converged && (state_.flexion_std_deg > 2.0 * std_gate_deg ||
                             state_.pronation_std_deg > 2.0 * std_gate_deg ||
                             state_.residual_ratio > 2.0 * params_.converged_residual_ratio_max)) {
      state_.converged = false;
      state_.converged_run = 0;
    }
    if (!state_.converged && (state_.steps_since_search >= params_.restart_after_steps ||
                              (state_.steps_since_search >= params_.restart_bad_fit_after_steps &&
                               state_.residual_ratio > params_.converged_residual_ratio_max))) {
      start_search(true);  // the current estimate is one of the starts: a restart cannot lose it
    }
  }

  // The std-dev gate: converged_std_deg, widened on rigid mounts by the joint's misfit.
  double converged_std_gate_deg() const {
    const double ratio_ref = params_.converged_std_misfit_ratio;
    if (!state_.rigid_mounts || !(ratio_ref > 0.0) || !(state_.residual_ratio > ratio_ref)) {
      return params_.converged_std_deg;
    }
    const double max_factor = std::max(1.0, params_.converged_std_misfit_max_factor);
    return params_.converged_std_deg * std::min(state_.residual_ratio / ratio_ref, max_factor);
  }

  int heading_moving_samples_needed() const {
    return state_.heading_corroborated ? coefficients_.heading_corroborated_moving_samples
                                       : coefficients_.heading_converge_moving_samples;
  }

  // Low pass of the window heading (first order, alpha = dt / (tau + dt), on the unit circle), only
  // while observable; snaps on a jump of more than heading_snap_deg (start-up ambiguity resolved,
  // restart).
  void update_heading_output() {
    if (!estimating_heading()) return;
    if (!information_.heading_observable) {
      state_.heading_rating = 0.0;
      return;
    }
    const double dt = 1.0 / params_.sample_rate_hz;
    const double alpha = dt / (params_.heading_time_constant_s + dt);
    Eigen::Vector2d& out = state_.heading_output;
    if (!state_.heading_output_valid || out.dot(state_.heading) < coefficients_.heading_snap_cos) {
      out = state_.heading;
      state_.heading_output_valid = true;
    } else {
      const Eigen::Vector2d mixed = out + alpha * (state_.heading - out);
      const double norm = mixed.norm();
      if (norm > 1e-9) out = mixed / norm;
    }
    const double info_part = std::min(1.0, information_.heading_rad_s / (2.0 * params_.min_heading_information_rad_s));
    const double std_part = std::max(0.0, 1.0 - state_.heading_std_deg / 2.0);
    state_.heading_rating = info_part * std_part;
  }

  Params params_;
  AxisPolicyCoefficients coefficients_;
  AxisPolicyState state_;
  AxisInformation information_;
};

}  // namespace axis_detail
}  // namespace elbowcal
