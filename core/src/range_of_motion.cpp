#include "elbowcal/range_of_motion.hpp"

#include <cmath>
#include <limits>

namespace elbowcal {

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

int bin_of(double angle_deg) {
  const double position = std::floor((angle_deg - AngleDistribution::kLow_deg) / AngleDistribution::kBinWidth_deg);
  if (!(position > 0.0)) return 0;  // also NaN
  if (position >= AngleDistribution::kBins - 1) return AngleDistribution::kBins - 1;
  return static_cast<int>(position);
}
}  // namespace

// --- AngleDistribution
// ----------------------------------------------------------------------------

void AngleDistribution::add(double angle_deg) {
  if (!std::isfinite(angle_deg)) return;
  ++counts_[static_cast<std::size_t>(bin_of(angle_deg))];
  if (rows_ == 0 || angle_deg < min_deg_) min_deg_ = angle_deg;
  if (rows_ == 0 || angle_deg > max_deg_) max_deg_ = angle_deg;
  ++rows_;
}

void AngleDistribution::reset() {
  counts_.fill(0);
  rows_ = 0;
  min_deg_ = max_deg_ = 0.0;
}

double AngleDistribution::order_statistic(uint64_t k) const {
  if (k == 0) return min_deg_;
  if (k + 1 >= rows_) return max_deg_;
  uint64_t below = 0;
  for (int b = 0; b < kBins; ++b) {
    below += counts_[static_cast<std::size_t>(b)];
    if (below > k) {
      const double centre = kLow_deg + (b + 0.5) * kBinWidth_deg;
      // The extremes' own bins hold values no further out than the extremes.
      return std::fmin(std::fmax(centre, min_deg_), max_deg_);
    }
  }
  return max_deg_;
}

double AngleDistribution::percentile(double p) const {
  const double h = static_cast<double>(rows_ - 1) * p / 100.0;
  const double below = std::floor(h);
  const auto k = static_cast<uint64_t>(below);
  const double low = order_statistic(k);
  if (h == below) return low;
  return low + (h - below) * (order_statistic(k + 1) - low);
}

AngleRange AngleDistribution::range() const {
  AngleRange r;
  r.rows = rows_;
  if (rows_ == 0) {
    r.min_deg = r.max_deg = r.range_deg = r.p5_deg = r.p95_deg = kNaN;
    return r;
  }
  r.min_deg = min_deg_;
  r.max_deg = max_deg_;
  r.range_deg = max_deg_ - min_deg_;
  r.p5_deg = percentile(5.0);
  r.p95_deg = percentile(95.0);
  return r;
}

// --- RepetitionCounter
// ----------------------------------------------------------------------------

void RepetitionCounter::add(double flexion_deg) {
  if (!std::isfinite(flexion_deg)) {
    break_run();
    return;
  }
  if (!in_run_) {
    in_run_ = true;
    rising_seen_ = false;
    low_deg_ = flexion_deg;
    return;
  }
  if (!rising_seen_) {
    if (flexion_deg < low_deg_) low_deg_ = flexion_deg;
    if (flexion_deg - low_deg_ >= prominence_deg_) {
      rising_seen_ = true;
      high_deg_ = flexion_deg;
    }
    return;
  }
  if (flexion_deg > high_deg_) {
    high_deg_ = flexion_deg;
  } else if (high_deg_ - flexion_deg >= prominence_deg_) {
    ++count_;
    rising_seen_ = false;
    low_deg_ = flexion_deg;
  }
}

void RepetitionCounter::break_run() {
  in_run_ = false;
  rising_seen_ = false;
}

void RepetitionCounter::reset() { *this = RepetitionCounter(prominence_deg_); }

// --- CompensatedSum
// ------------------------------------------------------------------------------

void CompensatedSum::add(double x) {
  const double t = sum + x;
  compensation += std::fabs(sum) >= std::fabs(x) ? (sum - t) + x : (x - t) + sum;
  sum = t;
}

// --- RangeOfMotion
// --------------------------------------------------------------------------------

RangeOfMotion::RangeOfMotion(const RangeOfMotionParams& params)
    : params_(params), repetitions_(params.repetition_prominence_deg) {}

void RangeOfMotion::add(const TrackerOutput& out, double dt_s) {
  const double dt = std::isfinite(dt_s) && dt_s > 0.0 ? dt_s : 0.0;
  duration_s_.add(dt);
  if (out.state == TrackerState::tracking) tracking_s_.add(dt);
  const bool flexion = has_flexion(out) && std::isfinite(out.flexion_deg);
  const bool pronation = has_pronation(out) && std::isfinite(out.pronation_deg);
  if (flexion || pronation) with_angles_s_.add(dt);
  if (flexion) {
    flexion_.add(out.flexion_deg);
    repetitions_.add(out.flexion_deg);
  } else {
    repetitions_.break_run();
  }
  if (pronation) pronation_.add(out.pronation_deg);
}

RangeOfMotionSummary RangeOfMotion::summary() const {
  RangeOfMotionSummary s;
  s.flexion = flexion_.range();
  s.pronation = pronation_.range();
  s.tracking_s = tracking_s_.value();
  s.with_angles_s = with_angles_s_.value();
  s.duration_s = duration_s_.value();
  s.flexion_repetitions = repetitions_.count();
  s.repetition_prominence_deg = params_.repetition_prominence_deg;
  return s;
}

void RangeOfMotion::reset() {
  flexion_.reset();
  pronation_.reset();
  repetitions_.reset();
  tracking_s_ = with_angles_s_ = duration_s_ = CompensatedSum{};
}

}  // namespace elbowcal
