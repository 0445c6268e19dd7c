#include "elbowcal/convert/imu_series.hpp"

#include <algorithm>

#include "elbowcal/recording/input_checks.hpp"

namespace elbowcal::convert {

double gap_threshold_s(double median_period_s) {
  return std::max(recording::kGapMin_s, recording::kGapMinPeriods * median_period_s);
}

SeriesTiming timing(const ImuSeries& series) {
  SeriesTiming out;
  const auto& s = series.samples;
  if (s.size() < 2) return out;
  std::vector<double> steps(s.size() - 1);
  for (std::size_t i = 1; i < s.size(); ++i) steps[i - 1] = s[i].t_s - s[i - 1].t_s;
  std::vector<double> sorted = steps;
  const std::size_t mid = sorted.size() / 2;
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(mid), sorted.end());
  out.median_period_s = sorted[mid];
  const double gap = gap_threshold_s(out.median_period_s);
  for (std::size_t i = 0; i < steps.size(); ++i) {
    if (steps[i] > gap) {
      if (!out.gaps++) {
        out.first_gap_line = s[i + 1].line;
        out.first_gap_s = steps[i];
      }
    }
    if (steps[i] > 1.5 * out.median_period_s) {
      if (!out.dropped_steps++) out.first_dropped_line = s[i + 1].line;
    }
  }
  return out;
}

}  // namespace elbowcal::convert
