// Levenberg-Marquardt against the seed's fixed-step gradient descent on the same synthetic data:
// prints the table recorded in docs/axis-estimator.md (simulated time, not wall time) and checks
// the claims made there (LM converges within 5 s at every speed; GD's fixed step does not carry
// over across speeds).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <vector>

#include "axis_gradient_descent.hpp"
#include "elbowcal/joint_axis_estimator.hpp"
#include "test_joint_axis_estimator_synth.hpp"

namespace {

using namespace elbowcal;
using axis_synth::axis_error_deg;

struct Outcome {
  double within_2deg_s = std::numeric_limits<double>::infinity();  ///< after motion onset, stays
  double final_error_deg = 180.0;
  double mean_error_10_40s_deg = 0.0;
};

enum class Method { levenberg_marquardt, gradient_descent };
const char* to_string(Method m) { return m == Method::levenberg_marquardt ? "levenberg_marquardt" : "gradient_descent"; }

template <class Estimator>
Outcome run(double speed, uint64_t seed) {
  axis_synth::Config cfg;
  cfg.seed = seed;
  cfg.speed = speed;
  axis_synth::Arm arm(cfg);
  auto est = std::make_unique<Estimator>();
  const double duration_s = cfg.rest_s + 40.0;
  const long n = std::lround(duration_s * cfg.rate_hz);
  double last_bad = cfg.rest_s;
  double sum = 0.0;
  long count = 0;
  Outcome out;
  for (long k = 0; k < n; ++k) {
    const auto s = arm.next();
    est->push(s.gyr_upper_rad_s, s.gyr_fore_rad_s, s.q_upper, s.q_fore);
    est->step();
    const double e = std::max(axis_error_deg(est->flexion_axis(), arm.flexion_axis()),
                              axis_error_deg(est->pronation_axis(), arm.pronation_axis()));
    if (s.t_s >= cfg.rest_s && e >= 2.0) last_bad = s.t_s + 1.0 / cfg.rate_hz;
    if (s.t_s >= cfg.rest_s + 10.0) {
      sum += e;
      ++count;
    }
    out.final_error_deg = e;
  }
  out.within_2deg_s = last_bad - cfg.rest_s;
  if (last_bad >= duration_s - 0.5) out.within_2deg_s = std::numeric_limits<double>::infinity();
  out.mean_error_10_40s_deg = count > 0 ? sum / static_cast<double>(count) : 180.0;
  return out;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

TEST(JointAxisEstimatorCompare, LevenbergMarquardtVersusGradientDescent) {
  const std::vector<uint64_t> seeds = {201, 202, 203, 204, 205, 206};
  std::printf("| method | speed | seeds within 2 deg by 5 s | median time to 2 deg [s] | worst [s] | median final error [deg] | median mean error 10-40 s [deg] |\n");
  std::printf("|---|---|---|---|---|---|---|\n");
  for (double speed : {0.4, 1.0, 2.5}) {
    double median_time[2] = {0.0, 0.0};
    for (Method m : {Method::levenberg_marquardt, Method::gradient_descent}) {
      std::vector<double> t, fin, mean;
      int ok = 0;
      for (uint64_t seed : seeds) {
        const Outcome o = m == Method::levenberg_marquardt ? run<JointAxisEstimator<500>>(speed, seed)
                                                           : run<GradientDescentAxisEstimator<500>>(speed, seed);
        t.push_back(o.within_2deg_s);
        fin.push_back(o.final_error_deg);
        mean.push_back(o.mean_error_10_40s_deg);
        ok += o.within_2deg_s <= 5.0 ? 1 : 0;
        if (m == Method::levenberg_marquardt) {
          EXPECT_LE(o.within_2deg_s, 5.0) << "LM, speed " << speed << ", seed " << seed;
        }
      }
      const double worst = *std::max_element(t.begin(), t.end());
      median_time[m == Method::levenberg_marquardt ? 0 : 1] = median(t);
      std::printf("| %s | %.1f | %d / %zu | %.2f | %.2f | %.3f | %.3f |\n", to_string(m), speed, ok, seeds.size(),
                  median(t), worst, median(fin), median(mean));
    }
    EXPECT_LT(median_time[0], median_time[1]) << "LM must converge faster than GD at speed " << speed;
  }
}

}  // namespace
