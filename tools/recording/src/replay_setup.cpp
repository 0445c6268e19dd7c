#include "elbowcal/recording/replay_setup.hpp"

#include <algorithm>
#include <cmath>

namespace elbowcal::recording {

SampleRateEstimate estimate_sample_rate(const std::vector<RecordingRow>& probe) {
  std::vector<double> differences;
  for (std::size_t i = 1; i < probe.size(); ++i) {
    if (probe[i].t_finite && probe[i - 1].t_finite) {
      differences.push_back(probe[i].sample.t_s - probe[i - 1].sample.t_s);
    }
  }
  SampleRateEstimate out;
  out.differences = differences.size();
  if (differences.empty()) return out;
  std::sort(differences.begin(), differences.end());
  const std::size_t n = differences.size();
  out.median_period_s = n % 2 ? differences[n / 2] : 0.5 * (differences[n / 2 - 1] + differences[n / 2]);
  out.sample_rate_hz = 1.0 / out.median_period_s;
  return out;
}

TrackerParams replay_tracker_params(const ReplayTrackerSetup& setup) {
  TrackerParams params;
  params.sample_rate_hz = setup.sample_rate_hz;
  params.side = setup.side;
  if (setup.heading_set) params.heading = setup.heading;
  if (setup.startup_until_timeout) params.filter.end_startup_at_rest_end = false;
  params.zero_at_t_s = setup.zero_at_t_s;
  return params;
}

const char* heading_option_name(HeadingMode mode) {
  switch (mode) {
    case HeadingMode::imu_6d: return "6d";
    case HeadingMode::mag_9d: return "9d";
    case HeadingMode::automatic: return "auto";
  }
  return "auto";
}

OutputRecord skipped_row_record(const TrackerOutput* last_out, const RecordingRow& row) {
  OutputRecord record;
  if (last_out) record = make_output_record(*last_out);
  record.tracker.t_s = row.sample.t_s;
  record.t_valid = row.t_finite;
  record.tracker.angles_valid = false;
  record.tracker.quality = 0.0;
  record.tracker.hold = HoldReason::bad_sample;
  return record;
}

void FitStats::add_hold(HoldReason r) {
  const int i = static_cast<int>(r);
  if (i >= 0 && i < kHoldReasons) ++hold_ticks[static_cast<std::size_t>(i)];
  ++rows;
}

void FitStats::add_tick(const TrackerOutput& out, const ElbowTracker::AxisEstimator& est) {
  add_hold(out.hold);
  if (!est.has_estimate()) return;
  ++ticks_with_estimate;
  const double ratio = est.residual_ratio();
  if (std::isfinite(ratio)) {
    residual_ratio_sum += ratio;
    if (ratio < est.params().converged_residual_ratio_max) ++residual_ratio_below_gate;
  }
  const double sf = est.flexion_axis_std_deg();
  const double sp = est.pronation_axis_std_deg();
  if (std::isfinite(sf) && std::isfinite(sp)) {
    flexion_std_sum_deg += sf;
    pronation_std_sum_deg += sp;
    ++std_samples;
  }
}

}  // namespace elbowcal::recording
