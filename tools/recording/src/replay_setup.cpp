#include "elbowcal/recording/replay_setup.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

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
  if (std::isfinite(setup.window_low_pass_hz)) params.window_low_pass_hz = setup.window_low_pass_hz;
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

std::string soft_tissue_text(const TrackerSummary& s, const TrackerParams& p) {
  if (!s.window_low_pass_engaged) return "";
  char text[160];
  std::snprintf(text, sizeof text,
                "the sensors wobble on their segments (%.1f %% of the gyro power above %g Hz): the axis window "
                "low-passed from t = %.3f s",
                100.0 * s.window_high_frequency_share, p.window_low_pass_hz, s.window_low_pass_engaged_t_s);
  return text;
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

void append_run_summary(JsonObject& j, const ElbowTracker& tracker, uint64_t rezeros, const TrackerOutput* last_out,
                        const TrackerOutput* last_axes_out, const FitStats& fit) {
  const TrackerSummary& s = tracker.summary();
  const bool have_last = last_out != nullptr;
  const bool have_axes = last_axes_out != nullptr;
  const TrackerOutput none;
  if (!have_last) last_out = &none;
  if (!have_axes) last_axes_out = &none;
  j.boolean("zero_pose_taken", s.zero_pose_taken);
  j.number_or_null("zero_pose_t_s", s.zero_pose_taken, s.zero_pose_t_s);
  j.boolean("zero_pose_joint_still", s.zero_pose_joint_still);
  j.integer("rezeros", rezeros);
  j.boolean("motion_started", s.motion_started);
  j.number_or_null("motion_onset_t_s", s.motion_started, s.motion_onset_t_s);
  j.boolean("window_low_pass_engaged", s.window_low_pass_engaged);
  j.number_or_null("window_low_pass_engaged_t_s", s.window_low_pass_engaged, s.window_low_pass_engaged_t_s);
  j.number("window_high_frequency_share", s.window_high_frequency_share);
  j.boolean("converged", s.converged);
  j.number_or_null("converged_t_s", s.converged, s.converged_t_s);
  j.number_or_null("converged_after_onset_s", s.converged && s.motion_started,
                   s.converged_t_s - s.motion_onset_t_s);
  j.key("final_state");
  j.text += have_last ? std::string("\"") + to_string(last_out->state) + "\"" : "null";
  j.number_or_null("final_quality", have_last, last_out->quality);
  j.boolean("axes_valid", have_axes);
  j.vec("flexion_axis", have_axes, last_axes_out->flexion_axis_upper);
  j.vec("pronation_axis", have_axes, last_axes_out->pronation_axis_fore);
  {
    const auto& est = tracker.axis_estimator();
    const bool e = est.has_estimate();
    JsonObject f;
    f.boolean("has_estimate", e);
    f.boolean("converged", est.converged());
    f.number_or_null("residual_ratio_final", e, est.residual_ratio());
    f.number_or_null("residual_ratio_mean", fit.ticks_with_estimate > 0,
                     fit.mean(fit.residual_ratio_sum, fit.ticks_with_estimate));
    f.number_or_null("rms_residual_rad_s_final", e, est.rms_residual_rad_s());
    f.number("residual_ratio_gate", est.params().converged_residual_ratio_max);
    f.integer("ticks_with_estimate", fit.ticks_with_estimate);
    f.integer("ticks_residual_ratio_below_gate", fit.residual_ratio_below_gate);
    f.number_or_null("flexion_axis_std_deg_final", e, est.flexion_axis_std_deg());
    f.number_or_null("pronation_axis_std_deg_final", e, est.pronation_axis_std_deg());
    f.number_or_null("flexion_axis_std_deg_mean", fit.std_samples > 0,
                     fit.mean(fit.flexion_std_sum_deg, fit.std_samples));
    f.number_or_null("pronation_axis_std_deg_mean", fit.std_samples > 0,
                     fit.mean(fit.pronation_std_sum_deg, fit.std_samples));
    f.number("axis_std_gate_deg", est.params().converged_std_deg);
    f.integer("steps_total", est.steps_total());
    f.integer("restarts", est.restarts());
    f.string("last_hold", to_string(est.last_hold()));
    // The quality figure's zero points (docs/tracker.md), to read the final quality against the fit.
    f.number("quality_axis_std_zero_deg", tracker.params().quality_axis_std_zero_deg);
    f.number("quality_residual_ratio_zero", tracker.params().quality_residual_ratio_zero);
    j.raw("fit", f.done());
    JsonObject h;
    for (int i = 0; i < FitStats::kHoldReasons; ++i) {
      h.integer(to_string(static_cast<HoldReason>(i)), fit.hold_ticks[static_cast<std::size_t>(i)]);
    }
    j.raw("hold_ticks", h.done());
  }
}

}  // namespace elbowcal::recording
