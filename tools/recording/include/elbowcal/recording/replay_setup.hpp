// The pieces of a replay that elbow-replay and the Python module (python/, docs/python.md) share, so
// that both drive the tracker identically on the same samples: the sample rate from the first rows,
// the TrackerParams from the options, the output row of a sample the tracker does not see, and the
// estimator's fit statistics over the run. Host-side only (allocates).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "elbowcal/recording/json_object.hpp"
#include "elbowcal/recording/output_csv.hpp"
#include "elbowcal/recording/recording_reader.hpp"
#include "elbowcal/tracker.hpp"

namespace elbowcal::recording {

/// Rows read ahead to estimate the sample rate (median of up to kRateProbeRows-1 differences).
constexpr std::size_t kRateProbeRows = 101;
/// Used when the recording has fewer than two finite timestamps [Hz].
constexpr double kDefaultSampleRate_hz = 100.0;

struct SampleRateEstimate {
  double sample_rate_hz = kDefaultSampleRate_hz;
  double median_period_s = 0.0;  ///< 0 without any difference
  std::size_t differences = 0;   ///< consecutive differences of finite timestamps it used
};

/// The median of the consecutive differences of finite timestamps in `probe` (robust to a few
/// dropped or skipped samples), and the rate exactly 1 / median, no rounding: elbowd's raw log steps t
/// so that this gives exactly the rate elbowd gave its tracker (bit-identical replay).
SampleRateEstimate estimate_sample_rate(const std::vector<RecordingRow>& probe);

/// What a replay's options say about the tracker.
struct ReplayTrackerSetup {
  double sample_rate_hz = kDefaultSampleRate_hz;
  ArmSide side = ArmSide::right;
  bool heading_set = false;  ///< false: the tracker's default mode stands
  HeadingMode heading = HeadingMode::automatic;
  bool startup_until_timeout = false;  ///< clears OrientationFilterParams::end_startup_at_rest_end
  double zero_at_t_s = std::numeric_limits<double>::quiet_NaN();  ///< NaN: automatic zero pose
  /// TrackerParams::window_low_pass_hz [Hz]; NaN: the tracker's default.
  double window_low_pass_hz = std::numeric_limits<double>::quiet_NaN();
};
TrackerParams replay_tracker_params(const ReplayTrackerSetup& setup);

/// The option name of a heading mode: "6d", "9d" or "auto".
const char* heading_option_name(HeadingMode mode);

/// The summary's soft-tissue sentence ("the sensors wobble on their segments (...): the axis window
/// low-passed from t = ... s") for a run whose low-pass engaged; "" when it did not. elbow-replay and
/// elbowd print it after their own prefixes.
std::string soft_tissue_text(const TrackerSummary& s, const TrackerParams& p);

/// The output row of a row the tracker does not see (non-finite, beyond full scale): it keeps the
/// last output's state (if any), without angles, with quality 0 and hold bad_sample.
OutputRecord skipped_row_record(const TrackerOutput* last_out, const RecordingRow& row);

/// The estimator's fit over the run (does the recording fit a 2-DoF joint?): the residual ratio
/// RMS e / RMS |w_r| and the formal axis std-devs, sampled every tick with an axis estimate, and the
/// ticks per hold reason (the tracker output's hold; skipped rows count as bad_sample).
struct FitStats {
  static constexpr int kHoldReasons = static_cast<int>(HoldReason::flexion_not_observed) + 1;
  uint64_t ticks_with_estimate = 0;
  double residual_ratio_sum = 0.0;
  uint64_t residual_ratio_below_gate = 0;  ///< ticks with the ratio under the convergence gate
  double flexion_std_sum_deg = 0.0;
  double pronation_std_sum_deg = 0.0;
  uint64_t std_samples = 0;  ///< ticks with both std-devs finite (summed above)
  std::array<uint64_t, kHoldReasons> hold_ticks{};
  uint64_t rows = 0;  ///< rows counted in hold_ticks

  void add_hold(HoldReason r);
  /// One tick: its hold and the estimator's figures after it.
  void add_tick(const TrackerOutput& out, const ElbowTracker::AxisEstimator& estimator);
  double mean(double sum, uint64_t n) const { return n ? sum / static_cast<double>(n) : 0.0; }
};

/// The summary's keys from "zero_pose_taken" to "hold_ticks" (zero pose, re-zeros, onset,
/// convergence, final state and axes, the fit and the holds), the same for elbow-replay's
/// --summary-json and the Python module's summary. last_out / last_axes_out: the last output and the
/// last one with axes (nullptr: none).
void append_run_summary(JsonObject& j, const ElbowTracker& tracker, uint64_t rezeros, const TrackerOutput* last_out,
                        const TrackerOutput* last_axes_out, const FitStats& fit);

}  // namespace elbowcal::recording
