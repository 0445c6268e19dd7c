// ns per OrientationFilter<T>::update for T = float, double, Q7.24 fixed point; 6D and 9D.
//
//   bench_filter --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
//
// The input is a precomputed synthetic motion (4096 samples, 95 Hz: turning at up to 200 deg/s,
// noisy accelerometer with 2 g bursts, magnetometer in uT) so that the loop measures the filter only.
// For a callgrind instruction count per update, run with `--callgrind N` (no Google Benchmark):
//   valgrind --tool=callgrind --toggle-collect='*filter_step*' bench_filter --callgrind 20000
// and divide the collected instructions by the number of calls (see docs/filter-accuracy.md).
#include <benchmark/benchmark.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <vector>

#include "elbowcal/orientation_filter.hpp"

namespace {

using namespace elbowcal;

constexpr double kRateHz = 95.238;
constexpr std::size_t kSamples = 4096;

struct Inputs {
  std::vector<Vec3> gyr, acc, mag;
};

const Inputs& inputs() {
  static const Inputs in = [] {
    Inputs d;
    std::mt19937 rng(7);
    std::normal_distribution<double> n(0.0, 1.0);
    Quat q = Quat::Identity();
    const double ts = 1.0 / kRateHz;
    for (std::size_t i = 0; i < kSamples; ++i) {
      const double t = double(i) * ts;
      const Vec3 rate = Vec3(std::sin(0.7 * t), std::cos(0.45 * t), 0.6 * std::sin(0.3 * t)) * (200.0 * kRadPerDeg);
      q = q * Quat(Eigen::AngleAxisd(rate.norm() * ts, rate.normalized()));
      q.normalize();
      const Mat3 r_se = q.toRotationMatrix().transpose();
      Vec3 acc = r_se * Vec3(0, 0, kGravity_m_s2) + Vec3(n(rng), n(rng), n(rng)) * 0.1;
      if (i % 200 < 5) acc += Vec3(2.0, -1.0, 1.0) * kGravity_m_s2;
      d.gyr.push_back(rate + Vec3(0.01, -0.005, 0.002) + Vec3(n(rng), n(rng), n(rng)) * 0.005);
      d.acc.push_back(acc);
      d.mag.push_back(r_se * Vec3(0, 20, -40) + Vec3(n(rng), n(rng), n(rng)) * 0.3);
    }
    return d;
  }();
  return in;
}

// Not inlined, so that callgrind can attribute the instructions of exactly one update.
template <class T, bool kNineD>
__attribute__((noinline)) void filter_step(OrientationFilter<T>& f, std::size_t i) {
  const Inputs& in = inputs();
  if constexpr (kNineD) {
    f.update(in.gyr[i], in.acc[i], in.mag[i]);
  } else {
    f.update(in.gyr[i], in.acc[i]);
  }
}

template <class T, bool kNineD>
void BM_Update(benchmark::State& state) {
  OrientationFilter<T> f({}, 1.0 / kRateHz);
  (void)inputs();
  // Warm up past the start-up phases so the steady-state path is measured.
  for (std::size_t i = 0; i < kSamples; ++i) filter_step<T, kNineD>(f, i);
  std::size_t i = 0;
  for (auto _ : state) {
    filter_step<T, kNineD>(f, i);
    i = (i + 1) & (kSamples - 1);
  }
  benchmark::DoNotOptimize(f.orientation());
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations()));
}

BENCHMARK_TEMPLATE(BM_Update, float, false)->Name("update/float/6d");
BENCHMARK_TEMPLATE(BM_Update, float, true)->Name("update/float/9d");
BENCHMARK_TEMPLATE(BM_Update, double, false)->Name("update/double/6d");
BENCHMARK_TEMPLATE(BM_Update, double, true)->Name("update/double/9d");
BENCHMARK_TEMPLATE(BM_Update, Q7_24, false)->Name("update/fixed/6d");
BENCHMARK_TEMPLATE(BM_Update, Q7_24, true)->Name("update/fixed/9d");

template <class T, bool kNineD>
void run_fixed_count(std::size_t n) {
  OrientationFilter<T> f({}, 1.0 / kRateHz);
  for (std::size_t k = 0; k < n; ++k) filter_step<T, kNineD>(f, k & (kSamples - 1));
  const Quat q = f.orientation();
  std::printf("%s %s: %zu updates, w = %.6f\n", ScalarTraits<T>::name(), kNineD ? "9d" : "6d", n, q.w());
}

}  // namespace

int main(int argc, char** argv) {
  if (argc == 3 && std::strcmp(argv[1], "--callgrind") == 0) {
    const std::size_t n = std::strtoul(argv[2], nullptr, 10);
    (void)inputs();
    run_fixed_count<float, false>(n);
    run_fixed_count<float, true>(n);
    run_fixed_count<double, false>(n);
    run_fixed_count<double, true>(n);
    run_fixed_count<Q7_24, false>(n);
    run_fixed_count<Q7_24, true>(n);
    return 0;
  }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
