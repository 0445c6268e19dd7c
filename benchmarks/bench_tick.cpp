// One full tracker tick (2 orientation-filter updates, one axis-estimator step on the window, the
// zero-pose detector and the angle decomposition) for window lengths M in {100, 250, 500, 1000},
// in 9D (simulated magnetometers, auto after its hand-over to the magnetometers, delta fixed), 6D
// (no magnetometer columns: auto resolves to 6d and the estimator also fits the heading offset
// delta) and auto's start phase (magnetometers, hand-over disabled: the 6D step on the reference
// filters plus the 9d filters and their window filling alongside, the dearest tick).
//
//   build/host-release/benchmarks/bench_tick                      Google Benchmark, ns per tick
//                                          (BM_Tick<M> 9D, BM_Tick6D<M> 6D, BM_TickStart<M> start)
//   valgrind --tool=callgrind --instr-atstart=no build/host-release/benchmarks/bench_tick
//     --callgrind 500 2000 [6d|9d|start|start-soft]                 instructions per tick (M=500)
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

/// 60 s of simulated motion (seed 7), made once per mode; the benchmark loops over it after a
/// warm-up. 6D: the samples carry no magnetometer data.
std::vector<PairedSample> make_recording(bool mag) {
  sim::SimParams params;
  params.seed = 7;
  params.duration_s = 60.0;
  params.mag_enabled = mag;
  sim::ArmSimulator simulator(params);
  std::vector<PairedSample> out;
  sim::SimSample s;
  while (simulator.next(s)) out.push_back(s.imu);
  return out;
}

const std::vector<PairedSample>& recording(bool six_d) {
  static const std::vector<PairedSample> samples_9d = make_recording(true);
  static const std::vector<PairedSample> samples_6d = make_recording(false);
  return six_d ? samples_6d : samples_9d;
}

constexpr std::size_t kWarmupTicks = 1500;  // zero pose taken, axes converged, tracking (9D: handed over)

/// start_soft: the start phase with the soft-tissue low-pass engaged from the start on both windows
/// (the worst case: a wobbling wearer before the hand-over).
enum class Mode { nine_d, six_d, start_phase, start_soft };

/// auto's start phase for good: the hand-over needs an agreement that never ends.
TrackerParams tracker_params(Mode mode) {
  TrackerParams p;
  if (mode == Mode::start_phase || mode == Mode::start_soft) p.handover_agree_s = 1e9;
  if (mode == Mode::start_soft) p.window_wobble_share = 0.0;
  return p;
}

template <int kWindow, Mode kMode = Mode::nine_d>
void BM_Tick(benchmark::State& state) {
  const auto& samples = recording(kMode == Mode::six_d);
  auto tracker = std::make_unique<BasicElbowTracker<kWindow>>(tracker_params(kMode));
  for (std::size_t i = 0; i < kWarmupTicks; ++i) tracker->tick(samples[i]);
  std::size_t i = kWarmupTicks;
  for (auto _ : state) {
    benchmark::DoNotOptimize(tracker->tick(samples[i]));
    if (++i == samples.size()) {
      // Wrapping the recording is a jump in time and pose: a fresh, warmed-up tracker, untimed (an
      // old one would take the jump for a magnetic disturbance and pause its window: auto mode).
      state.PauseTiming();
      tracker = std::make_unique<BasicElbowTracker<kWindow>>(tracker_params(kMode));
      for (i = 0; i < kWarmupTicks; ++i) tracker->tick(samples[i]);
      state.ResumeTiming();
    }
  }
  state.counters["M"] = kWindow;
}
BENCHMARK(BM_Tick<100>);
BENCHMARK(BM_Tick<250>);
BENCHMARK(BM_Tick<500>);
BENCHMARK(BM_Tick<1000>);
template <int kWindow>
void BM_Tick6D(benchmark::State& state) {
  BM_Tick<kWindow, Mode::six_d>(state);
}
BENCHMARK(BM_Tick6D<100>);
BENCHMARK(BM_Tick6D<250>);
BENCHMARK(BM_Tick6D<500>);
BENCHMARK(BM_Tick6D<1000>);
template <int kWindow>
void BM_TickStart(benchmark::State& state) {
  BM_Tick<kWindow, Mode::start_phase>(state);
}
BENCHMARK(BM_TickStart<500>);
template <int kWindow>
void BM_TickStartSoft(benchmark::State& state) {
  BM_Tick<kWindow, Mode::start_soft>(state);
}
BENCHMARK(BM_TickStartSoft<500>);

/// Runs `ticks` ticks with callgrind instrumentation on, after the warm-up with it off.
template <int kWindow>
int callgrind_run(std::size_t ticks, Mode mode) {
  const bool six_d = mode == Mode::six_d;
  const auto& samples = recording(six_d);
  auto tracker = std::make_unique<BasicElbowTracker<kWindow>>(tracker_params(mode));
  for (std::size_t i = 0; i < kWarmupTicks; ++i) tracker->tick(samples[i]);
  std::size_t i = kWarmupTicks;
  double sink = 0.0;
  CALLGRIND_START_INSTRUMENTATION;
  for (std::size_t n = 0; n < ticks; ++n) {
    sink += tracker->tick(samples[i]).flexion_deg;
    if (++i == samples.size()) i = kWarmupTicks;
  }
  CALLGRIND_STOP_INSTRUMENTATION;
  std::printf("callgrind: %zu ticks at M=%d, %s%s, state %s (checksum %.3f)\n", ticks, kWindow,
              to_string(tracker->heading_in_effect()), tracker->in_start_phase() ? " start phase" : "",
              to_string(tracker->tick(samples[i]).state), sink);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if ((argc == 4 || argc == 5) && std::strcmp(argv[1], "--callgrind") == 0) {
    const int window = std::atoi(argv[2]);
    const auto ticks = static_cast<std::size_t>(std::atol(argv[3]));
    Mode mode = Mode::nine_d;
    if (argc == 5 && std::strcmp(argv[4], "6d") == 0) {
      mode = Mode::six_d;
    } else if (argc == 5 && std::strcmp(argv[4], "start") == 0) {
      mode = Mode::start_phase;
    } else if (argc == 5 && std::strcmp(argv[4], "start-soft") == 0) {
      mode = Mode::start_soft;
    } else if (argc == 5 && std::strcmp(argv[4], "9d") != 0) {
      std::fprintf(stderr, "bench_tick: --callgrind M N [6d|9d|start|start-soft]\n");
      return 2;
    }
    switch (window) {
      case 100: return callgrind_run<100>(ticks, mode);
      case 250: return callgrind_run<250>(ticks, mode);
      case 500: return callgrind_run<500>(ticks, mode);
      case 1000: return callgrind_run<1000>(ticks, mode);
      default: std::fprintf(stderr, "bench_tick: --callgrind M must be 100, 250, 500 or 1000\n"); return 2;
    }
  }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
