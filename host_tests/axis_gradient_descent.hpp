// The seed paper's step rule, for comparison with the estimator's Levenberg-Marquardt: a fixed step
// along the negative gradient of the mean cost J / n, always taken. Test and benchmark code only;
// the production estimator knows nothing of it. Same window, passes, gates, search and convergence
// rule as JointAxisEstimator (docs/axis-estimator.md, "Gradient descent").
#pragma once

#include <algorithm>

#include "elbowcal/joint_axis_estimator.hpp"

namespace elbowcal {

template <int kWindow>
class GradientDescentAxisEstimator : public JointAxisEstimator<kWindow> {
 public:
  /// step_size_s2: step = -step_size_s2 * grad(J / n) [s^2]; default 0.05 (tuned at normal speed).
  explicit GradientDescentAxisEstimator(const JointAxisEstimatorParams& params = {}, double step_size_s2 = 0.05)
      : JointAxisEstimator<kWindow>(params), step_size_s2_(step_size_s2) {}

  /// One gradient step at the accepted pair (the information gate does not apply), or a hold.
  AxisStepReport step() {
    AxisStepReport report;
    axis_detail::StepEvaluation ev;
    if (!this->evaluate_step(ev, report)) return report;
    axis_detail::AxisStepPolicy& policy = this->policy_;
    axis_detail::Hypothesis& h = policy.hypothesis(ev.index);
    policy.store_system(h, ev);
    h.relinearise = false;
    report.updated = true;
    const double moved_rad = gradient_step(policy, h, ev.samples);
    return policy.finish_step(ev, report, HoldReason::none, moved_rad);
  }

 private:
  double gradient_step(const axis_detail::AxisStepPolicy& policy, axis_detail::Hypothesis& h, double n) const {
    const Vec5 delta = -step_size_s2_ * (2.0 / n) * h.half_gradient;
    if (!delta.allFinite()) return 0.0;
    policy.set_candidate(h, delta);
    const double moved = std::max(axis_detail::axis_sine(h.flexion, h.candidate_flexion),
                                  axis_detail::axis_sine(h.pronation, h.candidate_pronation));
    h.flexion = h.candidate_flexion;
    h.pronation = h.candidate_pronation;
    h.heading = h.candidate_heading;
    h.has_candidate = false;
    h.cost_tracked = false;
    return moved;
  }

  double step_size_s2_;
};

}  // namespace elbowcal
