// One tick of the joint-axis estimator (push + step) for window lengths M in {100, 250, 500, 1000},
// on synthetic 2-DoF motion (both DoFs moving, so every tick runs a full pass over the window).
// Figures and the command: docs/axis-estimator.md.
#include <benchmark/benchmark.h>

#include <cstdio>
#include <memory>
#include <type_traits>
#include <vector>

#include "../host_tests/axis_gradient_descent.hpp"
#include "../host_tests/test_joint_axis_estimator_synth.hpp"
#include "elbowcal/joint_axis_estimator.hpp"

namespace {

using namespace elbowcal;

const std::vector<axis_synth::Sample>& motion() {
  static const std::vector<axis_synth::Sample> samples = [] {
    axis_synth::Config cfg;
    cfg.seed = 7;
    cfg.rest_s = 0.0;
    axis_synth::Arm arm(cfg);
    std::vector<axis_synth::Sample> out;
    for (int k = 0; k < 6000; ++k) out.push_back(arm.next());
    return out;
  }();
  return samples;
}

// One tick, kept out of line so callgrind can count it (--toggle-collect='*axis_tick*'); the
// number of calls is printed at exit so Ir / calls is the instruction count per tick.
long g_axis_ticks = 0;
struct TickCountReport {
  ~TickCountReport() { std::fprintf(stderr, "axis_tick calls: %ld\n", g_axis_ticks); }
} g_tick_count_report;

template <class Estimator>
[[gnu::noinline]] AxisStepReport axis_tick(Estimator& est, const axis_synth::Sample& s) {
  ++g_axis_ticks;
  est.push(s.gyr_upper_rad_s, s.gyr_fore_rad_s, s.q_upper, s.q_fore);
  return est.step();
}

// kGradientDescent: the seed's step rule (host_tests/axis_gradient_descent.hpp) instead of LM.
template <int kM, bool kGradientDescent, AxisHeadingMode kHeading = AxisHeadingMode::fixed>
void BM_AxisPushStep(benchmark::State& state) {
  using Estimator = std::conditional_t<kGradientDescent, GradientDescentAxisEstimator<kM>, JointAxisEstimator<kM>>;
  const auto& samples = motion();
  JointAxisEstimatorParams params;
  params.heading_mode = kHeading;
  auto est = std::make_unique<Estimator>(params);
  // Warm up past the search so the measurement is the steady tracking tick.
  size_t i = 0;
  for (; i < 1500; ++i) {
    const auto& s = samples[i];
    est->push(s.gyr_upper_rad_s, s.gyr_fore_rad_s, s.q_upper, s.q_fore);
    est->step();
  }
  long updated = 0;
  long passes = 0;
  for (auto _ : state) {
    const auto report = axis_tick(*est, samples[i]);
    benchmark::DoNotOptimize(report);
    updated += report.updated ? 1 : 0;
    passes += report.hypothesis >= 0 ? 1 : 0;
    if (++i == samples.size()) i = 1500;
  }
  state.counters["updated_fraction"] = benchmark::Counter(static_cast<double>(updated) / static_cast<double>(state.iterations()));
  state.counters["pass_fraction"] = benchmark::Counter(static_cast<double>(passes) / static_cast<double>(state.iterations()));
  state.counters["window"] = kM;
}

// Worst case of a tick: the pass that evaluates a candidate with derivatives and the accepted
// pair's cost (what an LM tick does when it has a pending candidate).
template <int kM>
void BM_AxisEvaluate(benchmark::State& state) {
  const auto& samples = motion();
  auto est = std::make_unique<JointAxisEstimator<kM>>();
  for (size_t i = 0; i < 1500; ++i) {
    const auto& s = samples[i];
    est->push(s.gyr_upper_rad_s, s.gyr_fore_rad_s, s.q_upper, s.q_fore);
    est->step();
  }
  const Vec3 a = est->flexion_axis();
  const Vec3 b = est->pronation_axis();
  for (auto _ : state) {
    const auto ev = est->evaluate(a, b);
    benchmark::DoNotOptimize(ev);
  }
  state.counters["window"] = kM;
}

constexpr bool kLm = false;
constexpr bool kGd = true;
BENCHMARK_TEMPLATE2(BM_AxisPushStep, 100, kLm);
BENCHMARK_TEMPLATE2(BM_AxisPushStep, 250, kLm);
BENCHMARK_TEMPLATE2(BM_AxisPushStep, 500, kLm);
BENCHMARK_TEMPLATE2(BM_AxisPushStep, 1000, kLm);
BENCHMARK_TEMPLATE2(BM_AxisPushStep, 500, kGd);
constexpr AxisHeadingMode kHeadingEstimated = AxisHeadingMode::estimated;
BENCHMARK_TEMPLATE(BM_AxisPushStep, 100, kLm, kHeadingEstimated);
BENCHMARK_TEMPLATE(BM_AxisPushStep, 500, kLm, kHeadingEstimated);
BENCHMARK_TEMPLATE(BM_AxisPushStep, 1000, kLm, kHeadingEstimated);
BENCHMARK_TEMPLATE(BM_AxisEvaluate, 100);
BENCHMARK_TEMPLATE(BM_AxisEvaluate, 500);
BENCHMARK_TEMPLATE(BM_AxisEvaluate, 1000);

}  // namespace

BENCHMARK_MAIN();
