// One full tracker tick (2 orientation-filter updates, one axis-estimator step on the window, the
// zero-pose detector and the angle decomposition) for window lengths M in {100, 250, 500, 1000}.
//
//   build/host-release/benchmarks/bench_tick                      Google Benchmark, ns per tick
//   valgrind --tool=callgrind --instr-atstart=no build/host-release/benchmarks/bench_tick
//     --callgrind 500 2000                                          instructions per tick (M=500)
// scripts/callgrind_tick.sh wraps the second form. Figures: docs/performance.md.
#include <benchmark/benchmark.h>
#include <valgrind/callgrind.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <vector>

#include "elbowcal/sim/arm_simulator.hpp"
#include "elbowcal/tracker.hpp"

namespace {

using namespace elbowcal;

/// 60 s of simulated 9D motion (seed 7), made once; the benchmark loops over it after a warm-up.
const std::vector<PairedSample>& recording() {
  static const std::vector<PairedSample> samples = [] {
    sim::SimParams params;
    params.seed = 7;
    params.duration_s = 60.0;
    sim::ArmSimulator simulator(params);
    std::vector<PairedSample> out;
    sim::SimSample s;
    while (simulator.next(s)) out.push_back(s.imu);
    return out;
  }();
  return samples;
}

constexpr std::size_t kWarmupTicks = 1500;  // zero pose taken, axes converged, tracking

template <int kWindow>
void BM_Tick(benchmark::State& state) {
  const auto& samples = recording();
  auto tracker = std::make_unique<BasicElbowTracker<kWindow>>();
  for (std::size_t i = 0; i < kWarmupTicks; ++i) tracker->tick(samples[i]);
  std::size_t i = kWarmupTicks;
  for (auto _ : state) {
    benchmark::DoNotOptimize(tracker->tick(samples[i]));
    if (++i == samples.size()) i = kWarmupTicks;
  }
  state.counters["M"] = kWindow;
}
BENCHMARK(BM_Tick<100>);
BENCHMARK(BM_Tick<250>);
BENCHMARK(BM_Tick<500>);
BENCHMARK(BM_Tick<1000>);

/// Runs `ticks` ticks with callgrind instrumentation on, after the warm-up with it off.
template <int kWindow>
int callgrind_run(std::size_t ticks) {
  const auto& samples = recording();
  auto tracker = std::make_unique<BasicElbowTracker<kWindow>>();
  for (std::size_t i = 0; i < kWarmupTicks; ++i) tracker->tick(samples[i]);
  std::size_t i = kWarmupTicks;
  double sink = 0.0;
  CALLGRIND_START_INSTRUMENTATION;
  for (std::size_t n = 0; n < ticks; ++n) {
    sink += tracker->tick(samples[i]).flexion_deg;
    if (++i == samples.size()) i = kWarmupTicks;
  }
  CALLGRIND_STOP_INSTRUMENTATION;
  std::printf("callgrind: %zu ticks at M=%d (checksum %.3f)\n", ticks, kWindow, sink);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc == 4 && std::strcmp(argv[1], "--callgrind") == 0) {
    const int window = std::atoi(argv[2]);
    const auto ticks = static_cast<std::size_t>(std::atol(argv[3]));
    switch (window) {
      case 100: return callgrind_run<100>(ticks);
      case 250: return callgrind_run<250>(ticks);
      case 500: return callgrind_run<500>(ticks);
      case 1000: return callgrind_run<1000>(ticks);
      default: std::fprintf(stderr, "bench_tick: --callgrind M must be 100, 250, 500 or 1000\n"); return 2;
    }
  }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
