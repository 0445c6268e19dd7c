// Pairing of two drifting 104 Hz streams onto the 100 Hz tick: both IMUs are resampled at the same
// instant, linear signals are reproduced exactly, smooth signals within the interpolation bound,
// no tick is lost over long runs with clock drift, and late / stalled / gapped streams are handled.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <random>

#include "elbowcal/firmware/pairing.hpp"
#include "test_portable_inputs.hpp"

namespace {

using elbowcal::ImuSample;
using elbowcal::PairedSample;
using elbowcal::Vec3;
using elbowcal::firmware::Pairer;
using elbowcal::firmware::PairingParams;
using elbowcal::firmware::PairResult;
using elbowcal::firmware::TimedImuSample;

// A chip with its own oscillator: period = nominal / (1 + drift), first edge at phase.
struct DriftingChip {
  double rate_hz = 104.0;
  double drift_ppm = 0.0;
  int64_t phase_ns = 0;
  int64_t k = 0;
  int64_t edge_ns(int64_t index) const {
    const double period_ns = 1e9 / (rate_hz * (1.0 + drift_ppm * 1e-6));
    return phase_ns + static_cast<int64_t>(std::llround(static_cast<double>(index) * period_ns));
  }
};

// The signal every chip measures (truth as a function of time in seconds).
using Signal = Vec3 (*)(double);
Vec3 linear_signal(double t) { return Vec3(0.5 + 2.0 * t, -1.0 + 0.25 * t, 3.0 - t); }
Vec3 sine_signal(double t) {
  return Vec3(elbowcal::test::portable_sin(2.0 * elbowcal::kPi * 1.0 * t), elbowcal::test::portable_cos(2.0 * elbowcal::kPi * 0.7 * t),
              0.3 * elbowcal::test::portable_sin(2.0 * elbowcal::kPi * 1.3 * t + 0.4));
}

ImuSample make_sample(Signal f, double t_s, double scale) {
  ImuSample s;
  s.gyr_rad_s = f(t_s) * scale;
  s.acc_m_s2 = f(t_s) * (2.0 * scale) + Vec3(0, 0, 9.81);
  return s;
}

struct RunResult {
  uint64_t ticks = 0;
  uint64_t paired = 0;
  double max_err_upper = 0.0;
  double max_err_fore = 0.0;
  double last_t_s = -1.0;
  bool t_increasing = true;
};

// Feeds both chips' samples as they "arrive" (edge + latency <= tick time) and pairs at every tick.
RunResult run(Signal f, DriftingChip upper, DriftingChip fore, double duration_s, int64_t latency_ns,
              const PairingParams& params = {}) {
  Pairer pairer(params);
  RunResult r;
  const int64_t tick_period_ns = 10'000'000;
  const int64_t t0_ns = 1'000'000'000;  // CLOCK_MONOTONIC-like offset
  upper.phase_ns += t0_ns;
  fore.phase_ns += t0_ns;
  int64_t iu = 0, jf = 0;
  const auto n_ticks = static_cast<int64_t>(duration_s * 100.0);
  for (int64_t k = 1; k <= n_ticks; ++k) {
    const int64_t tick_ns = t0_ns + k * tick_period_ns;
    while (upper.edge_ns(iu) + latency_ns <= tick_ns) {
      const int64_t e = upper.edge_ns(iu++);
      pairer.push_upper({e, make_sample(f, static_cast<double>(e - t0_ns) * 1e-9, 1.0)});
    }
    while (fore.edge_ns(jf) + latency_ns <= tick_ns) {
      const int64_t e = fore.edge_ns(jf++);
      pairer.push_fore({e, make_sample(f, static_cast<double>(e - t0_ns) * 1e-9, -0.5)});
    }
    PairedSample ps;
    int64_t newest = 0;
    ++r.ticks;
    if (pairer.pair(tick_ns, ps, newest) != PairResult::paired) continue;
    ++r.paired;
    const double tau_s = static_cast<double>(tick_ns - params.delay_ns - t0_ns) * 1e-9;
    const double t_expected = tau_s - static_cast<double>(pairer.epoch_ns() - t0_ns) * 1e-9;
    EXPECT_NEAR(ps.t_s, t_expected, 1e-9 * t_expected + 1e-12);
    if (r.paired > 1) {
      EXPECT_EQ(ps.t_s - r.last_t_s, elbowcal::firmware::kTickStep_s);  // exact steps
    }
    const ImuSample tu = make_sample(f, tau_s, 1.0);
    const ImuSample tf = make_sample(f, tau_s, -0.5);
    r.max_err_upper = std::max({r.max_err_upper, (ps.upper.gyr_rad_s - tu.gyr_rad_s).cwiseAbs().maxCoeff(),
                                (ps.upper.acc_m_s2 - tu.acc_m_s2).cwiseAbs().maxCoeff()});
    r.max_err_fore = std::max({r.max_err_fore, (ps.fore.gyr_rad_s - tf.gyr_rad_s).cwiseAbs().maxCoeff(),
                               (ps.fore.acc_m_s2 - tf.acc_m_s2).cwiseAbs().maxCoeff()});
    if (r.paired > 1 && ps.t_s <= r.last_t_s) r.t_increasing = false;
    r.last_t_s = ps.t_s;
    EXPECT_LE(newest, tick_ns);
  }
  EXPECT_EQ(pairer.stats().held_late, 0u);
  return r;
}

TEST(FirmwarePairing, LinearSignalsReproducedExactlyWithDriftingClocks) {
  std::mt19937 rng(11);
  for (int trial = 0; trial < 5; ++trial) {
    std::uniform_real_distribution<double> ppm(-20000.0, 20000.0);  // +-2 %: worse than ST's spec
    std::uniform_int_distribution<int64_t> phase(0, 9'000'000);
    DriftingChip up{104.0, ppm(rng), phase(rng)};
    DriftingChip fo{104.0, ppm(rng), phase(rng)};
    const RunResult r = run(linear_signal, up, fo, 30.0, 1'000'000);
    // Only the first couple of ticks may wait for samples at or before tau.
    EXPECT_GE(r.paired, r.ticks - 3) << "trial " << trial;
    EXPECT_LT(r.max_err_upper, 1e-9) << "trial " << trial;
    EXPECT_LT(r.max_err_fore, 1e-9) << "trial " << trial;
    EXPECT_TRUE(r.t_increasing);
  }
}

TEST(FirmwarePairing, SmoothSignalsWithinInterpolationBound) {
  // Linear interpolation error <= h^2/8 max|f''|; h <= 1/(104 * 0.98) s, |f''| <= (2 pi 1.3)^2 * 2.
  const double h = 1.0 / (104.0 * 0.98);
  const double bound = h * h / 8.0 * std::pow(2.0 * elbowcal::kPi * 1.3, 2.0) * 2.0 * 2.0 + 1e-12;
  std::mt19937 rng(23);
  for (int trial = 0; trial < 5; ++trial) {
    std::uniform_real_distribution<double> ppm(-20000.0, 20000.0);
    std::uniform_int_distribution<int64_t> phase(0, 9'000'000);
    // Sequenced: the second chip first, as GCC evaluates the arguments on x86-64 (the order of
    // function arguments is unspecified; test_portable_inputs.hpp).
    const DriftingChip fore{104.0, ppm(rng), phase(rng)};
    const DriftingChip upper{104.0, ppm(rng), phase(rng)};
    const RunResult r = run(sine_signal, upper, fore, 20.0,
                            2'000'000);
    EXPECT_LT(r.max_err_upper, bound);
    EXPECT_LT(r.max_err_fore, bound);
    EXPECT_GT(r.max_err_upper, 0.0);  // the test can see interpolation error at all
  }
}

TEST(FirmwarePairing, NoTickLostOverAnHourOfOppositeDrift) {
  // 104 Hz vs 100 Hz slips 4 samples a second; +-2 % drift in opposite directions on top.
  const RunResult r = run(linear_signal, {104.0, 20000.0, 0}, {104.0, -20000.0, 4'000'000}, 3600.0, 1'500'000);
  EXPECT_GE(r.paired, r.ticks - 3);
  EXPECT_LT(r.max_err_upper, 1e-6);
}

TEST(FirmwarePairing, BothImusAreResampledAtTheSameInstant) {
  // Identical signals on both chips, very different phases and drift: after resampling the two
  // sides must agree, i.e. they were evaluated at the same tau (the point of pairing).
  Pairer pairer;
  const int64_t t0 = 5'000'000'000;
  DriftingChip up{104.0, 15000.0, t0 + 100'000};
  DriftingChip fo{104.0, -15000.0, t0 + 7'300'000};
  int64_t iu = 0, jf = 0;
  int paired = 0;
  for (int64_t k = 1; k <= 1000; ++k) {
    const int64_t tick = t0 + k * 10'000'000;
    while (up.edge_ns(iu) + 500'000 <= tick) {
      const int64_t e = up.edge_ns(iu++);
      pairer.push_upper({e, make_sample(linear_signal, static_cast<double>(e) * 1e-9, 1.0)});
    }
    while (fo.edge_ns(jf) + 500'000 <= tick) {
      const int64_t e = fo.edge_ns(jf++);
      pairer.push_fore({e, make_sample(linear_signal, static_cast<double>(e) * 1e-9, 1.0)});
    }
    PairedSample ps;
    int64_t newest = 0;
    if (pairer.pair(tick, ps, newest) != PairResult::paired) continue;
    ++paired;
    EXPECT_LT((ps.upper.gyr_rad_s - ps.fore.gyr_rad_s).norm(), 1e-7);
  }
  EXPECT_GT(paired, 990);
}

TEST(FirmwarePairing, LateSampleIsHeldBrieflyThenStallIsReported) {
  PairingParams params;  // delay 15 ms, hold 25 ms
  Pairer pairer(params);
  const int64_t period = 9'615'385;
  int64_t t = 0;
  for (int i = 0; i < 5; ++i, t += period) {
    pairer.push_upper({t, make_sample(linear_signal, 0.0, 1.0)});
    pairer.push_fore({t, make_sample(linear_signal, 0.0, 1.0)});
  }
  const int64_t last = t - period;  // newest edge of both
  PairedSample ps;
  int64_t newest = 0;
  // tau = last + 5 ms: no sample after tau yet -> held.
  EXPECT_EQ(pairer.pair(last + 5'000'000 + params.delay_ns, ps, newest), PairResult::paired);
  EXPECT_EQ(newest, last);
  EXPECT_EQ(pairer.stats().held_late, 2u);
  // tau = last + 30 ms > hold: stalled, tick skipped.
  EXPECT_EQ(pairer.pair(last + 30'000'000 + params.delay_ns, ps, newest), PairResult::stalled);
  EXPECT_EQ(pairer.stats().skipped_stalled, 1u);
  // The stream resumes after a long silence: the bridge over the gap is refused ...
  const int64_t resume = last + 100'000'000;
  for (int i = 0; i < 4; ++i) {
    pairer.push_upper({resume + i * period, make_sample(linear_signal, 0.0, 1.0)});
    pairer.push_fore({resume + i * period, make_sample(linear_signal, 0.0, 1.0)});
  }
  EXPECT_EQ(pairer.pair(resume - 1'000'000 + params.delay_ns, ps, newest), PairResult::gap);
  // ... and pairing is back once tau is past the first new sample.
  EXPECT_EQ(pairer.pair(resume + 1'000'000 + params.delay_ns, ps, newest), PairResult::paired);
}

TEST(FirmwarePairing, OutOfOrderSamplesRejected) {
  Pairer pairer;
  pairer.push_upper({100, {}});
  pairer.push_upper({100, {}});
  pairer.push_upper({50, {}});
  EXPECT_EQ(pairer.stats().rejected_order, 2u);
}

TEST(FirmwarePairing, SamplesAgedBeforeTheFirstTickAreNotAnOverflow) {
  // elbowd's first tick comes ~250 ms after the chips start: 26 samples at 104 Hz, the history holds 16.
  Pairer pairer;
  for (int k = 0; k < 26; ++k) {
    pairer.push_upper({k * 9'600'000LL, {}});
    pairer.push_fore({k * 9'600'000LL + 1'000'000LL, {}});
  }
  EXPECT_EQ(pairer.stats().history_overflow, 0u);
  EXPECT_EQ(pairer.stats().aged_before_first_tick, 20u);  // 10 per IMU
  PairedSample ps;
  int64_t newest = 0;
  pairer.pair(24 * 9'600'000LL, ps, newest);
  // From the first tick on, a full history means the tick thread is behind: an overflow.
  for (int k = 26; k < 26 + 32; ++k) pairer.push_upper({k * 9'600'000LL, {}});
  EXPECT_GE(pairer.stats().history_overflow, 16u);
  EXPECT_EQ(pairer.stats().aged_before_first_tick, 20u);
}

TEST(FirmwarePairing, StartupWaitsForBothStreams) {
  Pairer pairer;
  PairedSample ps;
  int64_t newest = 0;
  pairer.push_upper({0, {}});
  pairer.push_upper({9'600'000, {}});
  EXPECT_EQ(pairer.pair(20'000'000, ps, newest), PairResult::startup);
  EXPECT_EQ(pairer.stats().skipped_startup, 1u);
}

}  // namespace
