// RangeOfMotion against direct definitions: numpy's linear-interpolation percentiles of the sorted values,
// and the prominence of every local maximum computed by brute force (elbow-plot's rule).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include "elbowcal/range_of_motion.hpp"

namespace elbowcal {
namespace {

double numpy_percentile(std::vector<double> v, double p) {
  std::sort(v.begin(), v.end());
  const double h = static_cast<double>(v.size() - 1) * p / 100.0;
  const auto k = static_cast<std::size_t>(std::floor(h));
  if (k + 1 >= v.size()) return v.back();
  return v[k] + (h - static_cast<double>(k)) * (v[k + 1] - v[k]);
}

/// Peaks of prominence >= p in one run (a plateau once), by the definition.
int reference_peaks(const std::vector<double>& x, double p) {
  int count = 0;
  const std::size_t n = x.size();
  std::size_t i = 1;
  while (i + 1 < n) {
    if (x[i - 1] < x[i]) {
      std::size_t j = i;
      while (j + 1 < n && x[j + 1] == x[i]) ++j;
      if (j + 1 < n && x[j + 1] < x[i]) {
        double left_min = x[i], right_min = x[i];
        for (std::size_t l = i; l-- > 0 && x[l] <= x[i];) left_min = std::min(left_min, x[l]);
        for (std::size_t r = j + 1; r < n && x[r] <= x[i]; ++r) right_min = std::min(right_min, x[r]);
        if (x[i] - std::max(left_min, right_min) >= p) ++count;
      }
      i = j + 1;
    } else {
      ++i;
    }
  }
  return count;
}

TrackerOutput row(double flexion_deg, double pronation_deg, TrackerState state = TrackerState::tracking) {
  TrackerOutput out;
  out.state = state;
  out.angles_valid = std::isfinite(flexion_deg) || std::isfinite(pronation_deg);
  out.flexion_observed = std::isfinite(flexion_deg);
  out.pronation_observed = std::isfinite(pronation_deg);
  out.flexion_deg = flexion_deg;
  out.pronation_deg = pronation_deg;
  return out;
}

TEST(RangeOfMotion, PercentilesMatchNumpyToHalfABin) {
  for (unsigned seed = 1; seed <= 6; ++seed) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> flexion(60.0, 35.0), pronation(-10.0, 25.0);
    auto rom = std::make_unique<RangeOfMotion>();
    std::vector<double> f, p;
    const int n = 200 + 900 * static_cast<int>(seed);
    for (int i = 0; i < n; ++i) {
      const double a = std::clamp(flexion(rng), -20.0, 160.0), b = pronation(rng);
      f.push_back(a);
      p.push_back(b);
      rom->add(row(a, b), 0.01);
    }
    const RangeOfMotionSummary s = rom->summary();
    ASSERT_EQ(s.flexion.rows, f.size());
    EXPECT_EQ(s.flexion.min_deg, *std::min_element(f.begin(), f.end()));
    EXPECT_EQ(s.flexion.max_deg, *std::max_element(f.begin(), f.end()));
    EXPECT_DOUBLE_EQ(s.flexion.range_deg, s.flexion.max_deg - s.flexion.min_deg);
    EXPECT_NEAR(s.flexion.p5_deg, numpy_percentile(f, 5), 0.0051) << "seed " << seed;
    EXPECT_NEAR(s.flexion.p95_deg, numpy_percentile(f, 95), 0.0051) << "seed " << seed;
    EXPECT_NEAR(s.pronation.p5_deg, numpy_percentile(p, 5), 0.0051) << "seed " << seed;
    EXPECT_NEAR(s.pronation.p95_deg, numpy_percentile(p, 95), 0.0051) << "seed " << seed;
    EXPECT_NEAR(s.tracking_s, 0.01 * n, 1e-9);
    EXPECT_NEAR(s.with_angles_s, 0.01 * n, 1e-9);
  }
}

TEST(RangeOfMotion, FewRowsAndEmpty) {
  auto rom = std::make_unique<RangeOfMotion>();
  RangeOfMotionSummary s = rom->summary();
  EXPECT_EQ(s.flexion.rows, 0u);
  EXPECT_TRUE(std::isnan(s.flexion.min_deg));
  EXPECT_TRUE(std::isnan(s.pronation.p95_deg));
  rom->add(row(12.5, std::nan("")), 0.01);
  s = rom->summary();
  EXPECT_EQ(s.flexion.rows, 1u);
  EXPECT_EQ(s.flexion.p5_deg, 12.5);
  EXPECT_EQ(s.flexion.p95_deg, 12.5);
  EXPECT_EQ(s.pronation.rows, 0u);
  rom->add(row(30.0, std::nan("")), 0.01);
  s = rom->summary();
  EXPECT_DOUBLE_EQ(s.flexion.p5_deg,
                   12.5 + 0.05 * 17.5);  // numpy: between the two values
  EXPECT_DOUBLE_EQ(s.flexion.p95_deg, 12.5 + 0.95 * 17.5);
  rom->reset();
  EXPECT_EQ(rom->summary().flexion.rows, 0u);
}

TEST(RangeOfMotion, TimesCountStatesAndAngles) {
  auto rom = std::make_unique<RangeOfMotion>();
  for (int i = 0; i < 100; ++i) rom->add(row(std::nan(""), std::nan(""), TrackerState::zeroing), 0.01);
  for (int i = 0; i < 50; ++i) rom->add(row(std::nan(""), 5.0, TrackerState::calibrating), 0.01);
  for (int i = 0; i < 200; ++i) rom->add(row(40.0, 5.0), 0.01);
  const RangeOfMotionSummary s = rom->summary();
  EXPECT_NEAR(s.duration_s, 3.5, 1e-9);
  EXPECT_NEAR(s.with_angles_s, 2.5, 1e-9);
  EXPECT_NEAR(s.tracking_s, 2.0, 1e-9);
  EXPECT_EQ(s.flexion.rows, 200u);
  EXPECT_EQ(s.pronation.rows, 250u);
}

TEST(RangeOfMotion, RepetitionsEqualPeaksOfTheProminenceOnRandomRuns) {
  int total = 0;
  for (unsigned seed = 1; seed <= 200; ++seed) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> step(0.0, 1.0 + seed % 7);
    std::uniform_int_distribution<int> length(2, 600);
    RepetitionCounter counter(20.0);
    int expected = 0;
    for (int run = 0; run < 3; ++run) {
      std::vector<double> x;
      double v = 0.0;
      const int n = length(rng);
      for (int i = 0; i < n; ++i) {
        v += step(rng);
        x.push_back(v);
      }
      for (const double s : x) counter.add(s);
      counter.break_run();
      expected += reference_peaks(x, 20.0);
    }
    EXPECT_EQ(static_cast<int>(counter.count()), expected) << "seed " << seed;
    total += expected;
  }
  EXPECT_GT(total, 200);  // the signals do have repetitions
}

TEST(RangeOfMotion, APlateauAndEqualPeaksWithoutADeepDipCountOnce) {
  const auto count = [](std::initializer_list<double> x) {
    RepetitionCounter counter(20.0);
    for (const double v : x) counter.add(v);
    return counter.count();
  };
  EXPECT_EQ(count({0, 30, 30, 30, 0}), 1u);  // a plateau
  EXPECT_EQ(count({20, 50, 40, 50, 20, 10}),
            1u);                                   // a 10 deg dip between equal peaks
  EXPECT_EQ(count({20, 50, 25, 50, 20, 10}), 2u);  // a 25 deg dip: two
  EXPECT_EQ(count({0, 19.9, 0, 19.9, 0}), 0u);     // below the prominence
  EXPECT_EQ(count({0, 20, 0}), 1u);                // exactly the prominence
  EXPECT_EQ(count({50, 0, 25}), 0u);               // a run starting high, ending on a rise
}

TEST(RangeOfMotion, RepetitionsOfASlowBendAndNoise) {
  auto rom = std::make_unique<RangeOfMotion>();
  std::mt19937 rng(3);
  std::normal_distribution<double> tremor(0.0, 2.0);
  const double kPi = 3.14159265358979323846;
  // 30 s of a 0.25 Hz bend of 0..90 deg with tremor: 7 full peaks, and an 8th at the very end (no fall).
  for (int i = 0; i < 3000; ++i) {
    const double t = i * 0.01;
    rom->add(row(45.0 - 45.0 * std::cos(2 * kPi * 0.25 * t) + tremor(rng), 0.0), 0.01);
  }
  EXPECT_EQ(rom->summary().flexion_repetitions, 7u);
  // A gap without flexion ends the run: the pending peak is not counted.
  rom->add(row(std::nan(""), 0.0), 0.01);
  rom->add(row(0.0, 0.0), 0.01);
  EXPECT_EQ(rom->summary().flexion_repetitions, 7u);
}

}  // namespace
}  // namespace elbowcal
