// elbow-replay: runs the core (ElbowTracker) tick by tick over a recording CSV and writes the output
// CSV (or JSON lines), streaming in constant memory. Summary on stderr, optionally as JSON.
// Usage and formats: docs/replay.md.
#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <concepts>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "elbowcal/recording/input_checks.hpp"
#include "elbowcal/recording/json_object.hpp"
#include "elbowcal/recording/output_csv.hpp"
#include "elbowcal/recording/output_guard.hpp"
#include "elbowcal/recording/recording_reader.hpp"
#include "elbowcal/recording/replay_setup.hpp"
#include "elbowcal/recording/rom_report.hpp"
#include "elbowcal/recording/unit_options.hpp"
#include "elbowcal/tracker.hpp"

namespace {

using namespace elbowcal;
using namespace elbowcal::recording;

constexpr int kExitOk = 0;
constexpr int kExitInput = 1;
constexpr int kExitUsage = 2;

/// Axis error threshold for "axes within truth" [deg].
constexpr double kAxisWithin_deg = 2.0;
/// Angle RMSE is also reported from this long after motion onset [s].
constexpr double kSettledAfterOnset_s = 10.0;

constexpr const char* kUsage =
    "usage: elbow-replay INPUT.csv [-o OUTPUT.csv] [--side left|right] [--heading 6d|9d|auto]\n"
    "                    [--json] [--quiet] [--summary-json FILE] [--startup-until-timeout]\n"
    "                    [--zero-at SECONDS] [--gyro-unit rad/s|deg/s] [--acc-unit m/s2|g]\n"
    "                    [--time-unit s|ms|us] [--full-precision] [--window-low-pass HZ]\n"
    "  INPUT.csv            recording CSV, '-' for stdin\n"
    "  -o OUTPUT.csv        write the output there instead of stdout (never overwrites)\n"
    "  --side left|right    arm side, selects the pronation sign (default right)\n"
    "  --heading 6d|9d|auto relative heading source (default: auto with magnetometer columns, else 6d)\n"
    "  --json               newline-delimited JSON instead of CSV\n"
    "  --full-precision     every number in the shortest form that reads back to the same double\n"
    "                       (default: angles and quality to 4 decimals, axes to 6)\n"
    "  --quiet              no summary on stderr (errors are still printed)\n"
    "  --summary-json FILE  write the summary as one JSON object (never overwrites)\n"
    "  --zero-at SECONDS    take the zero pose at this time of the recording (for recordings made\n"
    "                       without the still pose): averaged over what is still around it, else\n"
    "                       that single sample (default: the first still stretch of 0.5 s)\n"
    "  --window-low-pass HZ soft tissue: the cutoff of the axis window's gyro low-pass, engaged when\n"
    "                       the sensors wobble on their segments (default 5.5; 0: never)\n"
    "  --startup-until-timeout  filters: keep the accelerometer start-up for its full 4 s even when a\n"
    "                       rest ends during it (the behaviour before it ended there; for comparison)\n"
    "  --gyro-unit rad/s|deg/s  unit of gyr1_*, gyr2_* (default rad/s)\n"
    "  --acc-unit m/s2|g    unit of acc1_*, acc2_* (default m/s2)\n"
    "  --time-unit s|ms|us  unit of t (default s); the output's t is in seconds\n"
    "exit codes: 0 ok, 1 input/output error, 2 usage error\n";

/// The --heading option (issue 6): where the relative heading of the two IMUs comes from.
enum class HeadingOption : uint8_t { six_d, nine_d, automatic };
const char* heading_name(HeadingOption m) {
  switch (m) {
    case HeadingOption::six_d: return "6d";
    case HeadingOption::nine_d: return "9d";
    case HeadingOption::automatic: return "auto";
  }
  return "?";
}

void set_heading(elbowcal::TrackerParams& params, HeadingOption option) {
  using Mode = elbowcal::HeadingMode;
  params.heading = option == HeadingOption::six_d   ? Mode::imu_6d
                   : option == HeadingOption::nine_d ? Mode::mag_9d
                                                     : Mode::automatic;
}

/// The option name of the mode in `params`.
const char* heading_param_name(const elbowcal::TrackerParams& params) {
  using Mode = elbowcal::HeadingMode;
  if (params.heading == Mode::imu_6d) return "6d";
  if (params.heading == Mode::mag_9d) return "9d";
  return "auto";
}

/// What an elbowd raw log's comment line "tick 100 Hz (t step ...), pairing delay N ms, side S,
/// heading H" says (firmware/src/main.cpp writes it; logs before the heading key have no heading).
struct RawLogSettings {
  bool device_log = false;  ///< the comment line of elbowd's raw log is there
  bool has_side = false;
  ArmSide side = ArmSide::right;
  bool has_heading = false;
  HeadingOption heading = HeadingOption::automatic;
};

RawLogSettings raw_log_settings(const std::vector<std::string>& comments) {
  RawLogSettings out;
  for (const std::string& c : comments) {
    if (c.rfind("tick 100 Hz (t step ", 0) != 0) continue;
    out.device_log = true;
    // The value after ", <key> ", up to the next comma or the end.
    const auto value_of = [&c](const std::string& key) -> std::string {
      const std::string tag = ", " + key + " ";
      const std::size_t at = c.find(tag);
      if (at == std::string::npos) return "";
      const std::size_t from = at + tag.size();
      const std::size_t to = c.find(',', from);
      return c.substr(from, to == std::string::npos ? std::string::npos : to - from);
    };
    const std::string side = value_of("side");
    if (side == "left" || side == "right") {
      out.has_side = true;
      out.side = side == "left" ? ArmSide::left : ArmSide::right;
    }
    const std::string heading = value_of("heading");
    if (heading == "6d" || heading == "9d" || heading == "auto") {
      out.has_heading = true;
      out.heading = heading == "6d"   ? HeadingOption::six_d
                    : heading == "9d" ? HeadingOption::nine_d
                                      : HeadingOption::automatic;
    }
    break;
  }
  return out;
}

struct Options {
  std::string input;
  std::string output;  ///< empty: stdout
  ArmSide side = ArmSide::right;
  bool side_given = false;
  bool heading_given = false;
  HeadingOption heading = HeadingOption::automatic;
  bool json = false;
  bool full_precision = false;  ///< --full-precision: shortest round-trip numbers (the Python module's test)
  bool quiet = false;
  std::string summary_json;  ///< empty: none
  bool startup_until_timeout = false;  ///< clears OrientationFilterParams::end_startup_at_rest_end
  double zero_at_t_s = std::numeric_limits<double>::quiet_NaN();  ///< --zero-at [s]; NaN: automatic
  double window_low_pass_hz = std::numeric_limits<double>::quiet_NaN();  ///< --window-low-pass [Hz]; NaN: default
  InputUnits units;  ///< --gyro-unit, --acc-unit, --time-unit
};

/// The whole of `v` as a finite number.
bool parse_finite(const std::string& v, double& out) {
  char* end = nullptr;
  const double x = std::strtod(v.c_str(), &end);
  if (v.empty() || end != v.c_str() + v.size() || !std::isfinite(x)) return false;
  out = x;
  return true;
}

int usage_error(const std::string& message) {
  std::fprintf(stderr, "elbow-replay: %s\n%s", message.c_str(), kUsage);
  return kExitUsage;
}

/// Returns -1 on success, else the exit code.
int parse_args(int argc, char** argv, Options& opt) {
  bool have_input = false;
  bool have_output = false;
  for (int i = 1; i < argc; ++i) {
    const std::string_view arg = argv[i];
    auto value = [&](std::string& out) -> bool {  // the option's argument
      if (i + 1 >= argc) return false;
      out = argv[++i];
      return true;
    };
    std::string v;
    if (arg == "-h" || arg == "--help") {
      std::fputs(kUsage, stdout);
      return kExitOk;
    } else if (arg == "-o" || arg == "--output") {
      if (!value(v) || v.empty()) return usage_error("-o needs a file name");
      if (have_output) return usage_error("-o given twice");
      have_output = true;
      opt.output = v == "-" ? std::string() : v;  // "-o -" is stdout
    } else if (arg == "--side") {
      if (!value(v)) return usage_error("--side needs left or right");
      if (v == "left") {
        opt.side = ArmSide::left;
      } else if (v == "right") {
        opt.side = ArmSide::right;
      } else {
        return usage_error("--side must be left or right, not \"" + v + "\"");
      }
      opt.side_given = true;
    } else if (arg == "--heading") {
      if (!value(v)) return usage_error("--heading needs 6d, 9d or auto");
      if (v == "6d") {
        opt.heading = HeadingOption::six_d;
      } else if (v == "9d") {
        opt.heading = HeadingOption::nine_d;
      } else if (v == "auto") {
        opt.heading = HeadingOption::automatic;
      } else {
        return usage_error("--heading must be 6d, 9d or auto, not \"" + v + "\"");
      }
      opt.heading_given = true;
    } else if (arg == "--json") {
      opt.json = true;
    } else if (arg == "--full-precision") {
      opt.full_precision = true;
    } else if (arg == "--quiet" || arg == "-q") {
      opt.quiet = true;
    } else if (arg == "--zero-at") {
      if (!value(v)) return usage_error("--zero-at needs a time in seconds");
      if (!parse_finite(v, opt.zero_at_t_s)) {
        return usage_error("--zero-at must be a finite time in seconds, not \"" + v + "\"");
      }
    } else if (arg == "--window-low-pass") {
      if (!value(v)) return usage_error("--window-low-pass needs a cutoff in Hz");
      if (!parse_finite(v, opt.window_low_pass_hz) || opt.window_low_pass_hz < 0.0) {
        return usage_error("--window-low-pass must be a cutoff in Hz >= 0 (0: off), not \"" + v + "\"");
      }
    } else if (is_unit_option(arg)) {  // --gyro-unit, --acc-unit, --time-unit (unit_options.hpp)
      std::string error;
      const bool has_value = value(v);
      if (!apply_unit_option(arg, has_value ? &v : nullptr, opt.units, error)) return usage_error(error);
    } else if (arg == "--startup-until-timeout") {
      opt.startup_until_timeout = true;
    } else if (arg == "--summary-json") {
      if (!value(v) || v.empty()) return usage_error("--summary-json needs a file name");
      opt.summary_json = v;
    } else if (arg.size() > 1 && arg.front() == '-') {
      return usage_error("unknown option \"" + std::string(arg) + "\"");
    } else {
      if (have_input) return usage_error("more than one input file");
      opt.input = std::string(arg);
      have_input = true;
    }
  }
  if (!have_input) return usage_error("no input file");
  if (!opt.output.empty() && opt.output == opt.summary_json) {
    return usage_error("-o and --summary-json name the same file");
  }
  return -1;
}

/// Opens a new file for writing; refuses to replace an existing one (O_EXCL via "wx").
std::FILE* create_new(const std::string& path, std::string& error) {
  std::FILE* f = std::fopen(path.c_str(), "wx");
  if (!f) {
    if (errno == EEXIST) {
      error = path + ": exists; elbow-replay never overwrites a file (remove it or choose another)";
    } else {
      error = path + ": cannot create: " + std::strerror(errno);
    }
  }
  return f;
}


// Summary text: a non-finite value (a tracker bug) prints as "n/a", never as nan.
std::string fmt(const char* format, double v) {
  if (!std::isfinite(v)) return "n/a";
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}
std::string fmt_vec(const Vec3& v) {
  return "[" + fmt("%.6f", v.x()) + ", " + fmt("%.6f", v.y()) + ", " + fmt("%.6f", v.z()) + "]";
}

/// Accuracy of one angle over a set of rows.
struct AngleAccuracy {
  ErrorStats flexion;
  ErrorStats pronation;
  uint64_t rows = 0;              ///< rows in the set with truth (including rows without angles)
  uint64_t rows_with_angles = 0;  ///< of those, rows with valid angles
};

class Replay {
 public:
  explicit Replay(const Options& opt) : opt_(opt), checks_(opt.units) {}
  int run();

 private:
  int input_error(const std::string& message);
  bool process(RecordingRow row);  ///< false: the output write failed
  void restart_after_gap();
  int finish_checks();
  uint64_t total_ticks() const { return ticks_before_ + tracker_->summary().ticks; }
  uint64_t total_tracker_skipped() const { return skipped_before_ + tracker_->summary().skipped_samples; }
  void print_summary() const;
  std::string summary_json() const;
  void add_accuracy(AngleAccuracy& acc, const RecordingRow& row, const TrackerOutput& out) const;

  const Options& opt_;
  std::unique_ptr<RecordingReader> reader_;
  std::unique_ptr<ElbowTracker> tracker_;
  TrackerParams params_;         ///< the tracker's parameters (a gap starts a new tracker with them)
  InputChecks checks_;           ///< units, gaps, full scale, signs, IMU order (input_checks.hpp)
  uint64_t ticks_before_ = 0;    ///< ticks of the trackers before the last gap
  uint64_t skipped_before_ = 0;  ///< their rejected samples
  std::unique_ptr<OutputCsvWriter> writer_;
  std::FILE* out_file_ = nullptr;
  std::FILE* summary_file_ = nullptr;
  HeadingOption heading_ = HeadingOption::six_d;  ///< the mode set (heading_origin_ != tracker_default)
  std::string heading_origin_ = "tracker_default";  ///< "option", "recording" or "tracker_default"
  ArmSide side_ = ArmSide::right;                  ///< the side in effect
  std::string side_origin_ = "default";            ///< "option", "recording" or "default"
  std::string heading_label_;                      ///< mode in effect (6d, 9d or auto)
  double sample_rate_hz_ = kDefaultSampleRate_hz;
  std::size_t rate_differences_ = 0;
  TrackerOutput last_out_;
  bool have_last_out_ = false;
  TrackerOutput last_axes_out_;  ///< last output with axes_valid
  bool have_axes_ = false;
  // Truth
  bool have_truth_axes_ = false;
  Vec3 last_flexion_axis_true_ = Vec3::UnitX();
  Vec3 last_pronation_axis_true_ = Vec3::UnitX();
  bool have_flexion_axis_true_ = false;
  bool have_pronation_axis_true_ = false;
  AxisConvergence axis_convergence_{kAxisWithin_deg};
  bool have_truth_angles_ = false;
  AngleAccuracy tracking_accuracy_;   ///< rows with state tracking and valid angles
  AngleAccuracy settled_accuracy_;    ///< rows from kSettledAfterOnset_s after motion onset
  double first_t_s_ = 0.0;
  double last_t_s_ = 0.0;
  bool have_t_ = false;
  FitStats fit_;
  uint64_t rezeros_ = 0;                ///< rows with rezero = 1 (re-zeros replayed)
  bool device_log_ = false;             ///< elbowd's raw log: gaps do not restart the tracker
  RangeOfMotion rom_;                   ///< over every output row (docs/replay.md, "Range of motion")
  std::vector<InputWarning> warnings_;  ///< the truncated last line, then the input checks' findings
};

int Replay::input_error(const std::string& message) {
  std::fprintf(stderr, "elbow-replay: %s\n", message.c_str());
  // An output that stops at an error is not a result: remove the files this run created, so the
  // output exists exactly when the run succeeded (and a re-run is not refused).
  if (out_file_) {
    std::fclose(out_file_);
    out_file_ = nullptr;
    std::remove(opt_.output.c_str());
  }
  if (summary_file_) {
    std::fclose(summary_file_);
    summary_file_ = nullptr;
    std::remove(opt_.summary_json.c_str());
  }
  release_outputs();
  return kExitInput;
}

// A gap in time is a break: a new tracker, so that neither the filters nor the axis window nor the
// zero pose's still run integrate across it (the sensors may have moved on the skin meanwhile, and
// each filter's heading is lost). --zero-at applies to the first stretch only.
void Replay::restart_after_gap() {
  ticks_before_ += tracker_->summary().ticks;
  skipped_before_ += tracker_->summary().skipped_samples;
  params_.zero_at_t_s = std::numeric_limits<double>::quiet_NaN();
  tracker_ = std::make_unique<ElbowTracker>(params_);
}

void Replay::add_accuracy(AngleAccuracy& acc, const RecordingRow& row, const TrackerOutput& out) const {
  if (!row.has_flexion_true && !row.has_pronation_true) return;
  ++acc.rows;
  if (!out.angles_valid) return;
  ++acc.rows_with_angles;
  if (row.has_flexion_true && out.flexion_observed) acc.flexion.add(wrap_deg(out.flexion_deg - row.flexion_true_deg));
  if (row.has_pronation_true && out.pronation_observed) {
    acc.pronation.add(wrap_deg(out.pronation_deg - row.pronation_true_deg));
  }
}

bool Replay::process(RecordingRow row) {
  // Also marks a row beyond full scale as bad. A gap restarts the tracker, except in elbowd's raw log:
  // there the device's tracker went on across it (a stalled stream), and the replay must equal it.
  if (checks_.add_row(row) && !device_log_) restart_after_gap();
  OutputRecord record;
  if (row.t_finite) {
    if (!have_t_) first_t_s_ = row.sample.t_s;
    have_t_ = true;
    last_t_s_ = row.sample.t_s;
  }
  if (row.rezero) {
    // The device's re-zero request, before the tick it preceded there (elbowd's raw log).
    tracker_->request_rezero();
    ++rezeros_;
    if (!opt_.quiet) std::fprintf(stderr, "elbow-replay: re-zero at t = %.3f s (line %llu)\n", row.sample.t_s,
                                  static_cast<unsigned long long>(row.line));
  }
  if (row.sample_finite) {
    const TrackerOutput out = tracker_->tick(row.sample);
    record = recording::make_output_record(out);
    last_out_ = out;
    have_last_out_ = true;
    fit_.add_tick(out, tracker_->axis_estimator());
    if (out.axes_valid) {
      last_axes_out_ = out;
      have_axes_ = true;
    }

    if (row.has_flexion_axis_true) {
      last_flexion_axis_true_ = row.flexion_axis_true_upper;
      have_flexion_axis_true_ = true;
    }
    if (row.has_pronation_axis_true) {
      last_pronation_axis_true_ = row.pronation_axis_true_fore;
      have_pronation_axis_true_ = true;
    }
    if (have_truth_axes_) {
      const double flex_err = have_flexion_axis_true_
                                  ? axis_error_deg(out.flexion_axis_upper, last_flexion_axis_true_) : 0.0;
      const double pro_err = have_pronation_axis_true_
                                 ? axis_error_deg(out.pronation_axis_fore, last_pronation_axis_true_) : 0.0;
      axis_convergence_.add(out.t_s, out.axes_valid, flex_err, pro_err);
    }
    if (have_truth_angles_) {
      if (out.angles_valid && out.state == TrackerState::tracking) {
        add_accuracy(tracking_accuracy_, row, out);
      }
      const TrackerSummary& s = tracker_->summary();
      if (s.motion_started && out.t_s >= s.motion_onset_t_s + kSettledAfterOnset_s) {
        add_accuracy(settled_accuracy_, row, out);
      }
    }
  } else {
    // Skipped: the estimator never sees it; the row keeps the last state, without angles.
    record = skipped_row_record(have_last_out_ ? &last_out_ : nullptr, row);
    fit_.add_hold(HoldReason::bad_sample);
  }
  rom_.add(record.tracker, 1.0 / sample_rate_hz_);
  return writer_->write(record);
}

int Replay::run() {
  std::string error;
  install_output_guard();  // SIGINT/SIGTERM mid-run: the files created here are removed
  if (!opt_.output.empty()) {
    out_file_ = create_new(opt_.output, error);
    if (!out_file_) return input_error(error);
    guard_output(opt_.output);
  }
  if (!opt_.summary_json.empty()) {
    summary_file_ = create_new(opt_.summary_json, error);
    if (!summary_file_) return input_error(error);
    guard_output(opt_.summary_json);
  }
  reader_ = RecordingReader::open(opt_.input, error);
  if (!reader_) return input_error(error);
  if (reader_->read_header() == ReadStatus::error) return input_error(reader_->error());

  const RecordingLayout& layout = reader_->layout();
  const bool has_mag = layout.has_mag_upper && layout.has_mag_fore;
  side_ = opt_.side;
  if (opt_.side_given) side_origin_ = "option";
  if (opt_.heading_given) {
    heading_ = opt_.heading;
    heading_origin_ = "option";
  }
  // An elbowd raw log names the side and heading mode its tracker ran with; an option overrides.
  const RawLogSettings logged = raw_log_settings(reader_->header_comments());
  device_log_ = logged.device_log;
  checks_.set_device_log(device_log_);
  if (!opt_.side_given && logged.has_side) {
    side_ = logged.side;
    side_origin_ = "recording";
  }
  if (!opt_.heading_given && logged.has_heading) {
    heading_ = logged.heading;
    heading_origin_ = "recording";
  }
  if (heading_origin_ != "tracker_default" && heading_ == HeadingOption::nine_d && !has_mag) {
    return input_error(reader_->display_name() + ":" + std::to_string(layout.header_line) +
                       (heading_origin_ == "option" ? ": --heading 9d" : ": the raw log's heading 9d") +
                       " needs magnetometer columns mag1_x..z and mag2_x..z");
  }
  have_truth_axes_ = layout.has_flexion_axis_true || layout.has_pronation_axis_true;
  have_truth_angles_ = layout.has_flexion_true || layout.has_pronation_true;

  // Read ahead a bounded number of rows for the sample rate: median of consecutive differences of
  // finite timestamps (robust to a few dropped or skipped samples).
  std::vector<RecordingRow> ahead;
  ahead.reserve(kRateProbeRows);
  bool ended = false;
  while (ahead.size() < kRateProbeRows) {
    RecordingRow row;
    const ReadStatus status = reader_->next(row);
    if (status == ReadStatus::error) return input_error(reader_->error());
    if (status == ReadStatus::end) {
      ended = true;
      break;
    }
    apply_units(opt_.units, row);
    ahead.push_back(row);
  }
  if (ahead.empty()) {
    return input_error(reader_->display_name() + ":" + std::to_string(reader_->line()) +
                       ": no data rows after the header");
  }
  // Exactly 1 / median, no rounding: elbowd's raw log steps t by kTickStep_s (firmware/pairing.hpp),
  // chosen so that this gives exactly the rate elbowd gave its tracker (bit-identical replay).
  const SampleRateEstimate rate = estimate_sample_rate(ahead);
  rate_differences_ = rate.differences;
  sample_rate_hz_ = rate.sample_rate_hz;
  const std::string probe_error = checks_.check_probe(ahead, rate.median_period_s, rate.differences,
                                                      reader_->display_name());
  if (!probe_error.empty()) return input_error(probe_error);

  ReplayTrackerSetup setup;
  setup.sample_rate_hz = sample_rate_hz_;
  setup.side = side_;
  // Without --heading (or a raw log's mode) the tracker's own default stands (auto).
  setup.heading_set = heading_origin_ != "tracker_default";
  if (setup.heading_set) set_heading(params_, heading_);
  setup.heading = params_.heading;
  setup.startup_until_timeout = opt_.startup_until_timeout;
  setup.zero_at_t_s = opt_.zero_at_t_s;
  setup.window_low_pass_hz = opt_.window_low_pass_hz;
  params_ = replay_tracker_params(setup);
  heading_label_ = setup.heading_set ? heading_name(heading_) : heading_param_name(params_);
  tracker_ = std::make_unique<ElbowTracker>(params_);

  OutputPrecision precision;
  if (opt_.full_precision) precision = OutputPrecision{-1, -1, -1};  // negative: the shortest form
  writer_ = std::make_unique<OutputCsvWriter>(out_file_ ? out_file_ : stdout,
                                              opt_.json ? OutputFormat::json_lines : OutputFormat::csv, precision);
  writer_->write_header();
  bool write_ok = true;
  for (const RecordingRow& row : ahead) write_ok = write_ok && process(row);
  ahead.clear();
  ahead.shrink_to_fit();
  if (!ended) {
    RecordingRow row;
    while (write_ok) {  // stop at the first failed write (full disk, closed pipe)
      const ReadStatus status = reader_->next(row);
      if (status == ReadStatus::error) return input_error(reader_->error());
      if (status == ReadStatus::end) break;
      apply_units(opt_.units, row);
      write_ok = process(row);
    }
  }
  if (!writer_->finish() || !write_ok) {
    return input_error((opt_.output.empty() ? std::string("<stdout>") : opt_.output) +
                       ": write error: " + std::strerror(errno));
  }
  if (finish_checks() != kExitOk) return kExitInput;
  if (out_file_) {
    const int rc = std::fclose(out_file_);
    out_file_ = nullptr;
    if (rc != 0) {
      std::fprintf(stderr, "elbow-replay: %s: write error: %s\n", opt_.output.c_str(), std::strerror(errno));
      std::remove(opt_.output.c_str());
      return input_error("output removed");
    }
  }
  if (!opt_.quiet) print_summary();
  if (summary_file_) {
    const std::string json = summary_json() + "\n";
    const bool ok = std::fwrite(json.data(), 1, json.size(), summary_file_) == json.size();
    const int rc = std::fclose(summary_file_);
    summary_file_ = nullptr;
    if (!ok || rc != 0) {
      std::remove(opt_.summary_json.c_str());
      std::fprintf(stderr, "elbow-replay: %s: write error\n", opt_.summary_json.c_str());
      release_outputs();
      return kExitInput;
    }
  }
  release_outputs();
  return kExitOk;
}

// The end-of-run input checks: an error (the result is meaningless) removes the outputs; warnings
// are printed at once, also with --quiet, and go into the summary.
int Replay::finish_checks() {
  ImuOrderInput order;
  order.zero_pose_taken = tracker_->summary().zero_pose_taken;
  order.axes_valid = have_axes_;
  order.axes_converged = tracker_->axis_estimator().converged();
  order.acc_dir_upper = tracker_->zero_pose_detector().zero_pose().acc_dir_upper;
  order.acc_dir_fore = tracker_->zero_pose_detector().zero_pose().acc_dir_fore;
  order.flexion_axis_upper = last_axes_out_.flexion_axis_upper;
  order.pronation_axis_fore = last_axes_out_.pronation_axis_fore;
  const std::string error = checks_.finish(order, reader_->display_name());
  if (!error.empty()) {
    if (opt_.output.empty()) std::fprintf(stderr, "elbow-replay: the output on stdout is not valid:\n");
    return input_error(error);
  }
  if (reader_->last_line_truncated()) warnings_.push_back({"truncated_last_line", reader_->truncation()});
  for (const InputWarning& w : checks_.warnings()) warnings_.push_back(w);
  for (const InputWarning& w : warnings_) std::fprintf(stderr, "elbow-replay: warning: %s\n", w.message.c_str());
  return kExitOk;
}

void Replay::print_summary() const {
  const TrackerSummary& s = tracker_->summary();
  const std::string& name = reader_->display_name();
  auto line = [](const std::string& text) { std::fprintf(stderr, "%s\n", text.c_str()); };
  line("elbow-replay summary for " + name + ":");
  line("  samples:          " + std::to_string(reader_->rows()) + " rows, " + std::to_string(total_ticks()) +
       " ticks, t " + fmt("%.3f", first_t_s_) + " .. " + fmt("%.3f", last_t_s_) + " s");
  line("  sample rate:      " + fmt("%.3f", sample_rate_hz_) + " Hz" +
       (rate_differences_ ? " (median of the first " + std::to_string(rate_differences_) + " time differences)"
                          : std::string(" (default: fewer than two timestamps)")));
  std::string skipped = "  skipped NaN rows: " + std::to_string(reader_->skipped_rows());
  if (reader_->skipped_rows()) skipped += " (first at line " + std::to_string(reader_->first_skipped_line()) + ")";
  if (total_tracker_skipped()) skipped += "; tracker rejected " + std::to_string(total_tracker_skipped());
  line(skipped);
  if (checks_.beyond_full_scale_rows()) {
    line("  beyond full scale: " + std::to_string(checks_.beyond_full_scale_rows()) + " rows (bad samples; first at line " +
         std::to_string(checks_.first_beyond_full_scale_line()) + ")");
  }
  if (checks_.gap_count()) {
    std::string gaps("  gaps in time:     ");
    gaps += std::to_string(checks_.gap_count());
    gaps += device_log_ ? " (an elbowd raw log: the tracker went on across them, as on the device; "
                        : " (the tracker started afresh after each; ";
    gaps += "the first at line ";
    gaps += std::to_string(checks_.gaps().front().line);
    gaps += ")";
    line(gaps);
  }
  if (!warnings_.empty()) line("  warnings:         " + std::to_string(warnings_.size()) + " (above)");
  std::string heading = "  heading:          ";
  heading += heading_label_ + (heading_origin_ == "option"      ? ""
                               : heading_origin_ == "recording" ? " (from the raw log's comment)"
                                                                : " (tracker default)");
  line(heading);
  if (s.heading_source_switches || s.constraint_heading_ticks) {
    line("  heading source:   " + std::to_string(s.constraint_heading_ticks) + " ticks from the constraint, " +
         std::to_string(s.heading_source_switches) + " switches");
  }
  if (s.magnetometer_handover) {
    line("  magnetometers:    R's heading handed over at t = " + fmt("%.3f", s.magnetometer_handover_t_s) +
         " s (agreed with the constraint)");
  }
  if (s.window_low_pass_engaged) {
    std::string soft = "  soft tissue:      ";  // appended: GCC 12 -O3 -Wrestrict misfires on "lit" + string
    soft += soft_tissue_text(s, params_);
    line(soft);
  }
  line(std::string("  side:             ") + (side_ == ArmSide::left ? "left" : "right") +
       (side_origin_ == "recording" ? " (from the raw log's comment)" : ""));
  std::string zero = "  zero pose:        ";
  if (s.zero_pose_taken) {
    zero += "t = " + fmt("%.3f", s.zero_pose_t_s) + " s" +
            (std::isfinite(opt_.zero_at_t_s) ? " (--zero-at " + fmt("%.3f", opt_.zero_at_t_s) + " s)" : "") +
            (s.zero_pose_joint_still ? " (the joint still while the arm moved: no gyro bias taken from it)" : "");
  } else if (std::isfinite(opt_.zero_at_t_s)) {
    zero += "not taken: --zero-at " + fmt("%.3f", opt_.zero_at_t_s) + " s is past the recording's end";
  } else {
    zero += "not taken: no still stretch of 0.5 s (both IMUs); no angles without it. Give the time of a "
            "pose to zero on with --zero-at SECONDS";
  }
  line(zero);
  if (rezeros_) line("  re-zeros:         " + std::to_string(rezeros_) + " (from the recording's rezero column)");
  line("  motion onset:     " + (s.motion_started ? "t = " + fmt("%.3f", s.motion_onset_t_s) + " s" : "none"));
  std::string conv = "  axes converged:   ";
  if (s.converged) {
    conv += "t = " + fmt("%.3f", s.converged_t_s) + " s";
    if (s.motion_started) conv += " (" + fmt("%.3f", s.converged_t_s - s.motion_onset_t_s) + " s after motion onset)";
  } else {
    conv += "not converged";
  }
  line(conv);
  line(std::string("  final state:      ") + (have_last_out_ ? to_string(last_out_.state) : "none") +
       (have_last_out_ ? " (quality " + fmt("%.4f", last_out_.quality) + ")" : std::string()));
  if (have_axes_) {
    line("  flexion axis:     " + fmt_vec(last_axes_out_.flexion_axis_upper) + " (IMU1 frame)");
    line("  pronation axis:   " + fmt_vec(last_axes_out_.pronation_axis_fore) + " (IMU2 frame)");
  } else {
    line("  axes:             no estimate");
  }
  {
    const auto& est = tracker_->axis_estimator();
    const double gate = est.params().converged_residual_ratio_max;
    if (est.has_estimate()) {
      line("  residual ratio:   final " + fmt("%.3f", est.residual_ratio()) + " (RMS e " + fmt("%.3f", est.rms_residual_rad_s()) +
           " rad/s), mean " +
           fmt("%.3f", fit_.mean(fit_.residual_ratio_sum, fit_.ticks_with_estimate)) + " over " +
           std::to_string(fit_.ticks_with_estimate) + " ticks with an estimate (RMS e / RMS |w_r|; gate " +
           fmt("%.2f", gate) + ", under it in " +
           fmt("%.1f", 100.0 * static_cast<double>(fit_.residual_ratio_below_gate) /
                           static_cast<double>(std::max<uint64_t>(fit_.ticks_with_estimate, 1))) +
           "%)");
      line("  axis std-dev:     flexion final " + fmt("%.3f", est.flexion_axis_std_deg()) + " deg (mean " +
           fmt("%.3f", fit_.mean(fit_.flexion_std_sum_deg, fit_.std_samples)) + "), pronation final " +
           fmt("%.3f", est.pronation_axis_std_deg()) + " deg (mean " +
           fmt("%.3f", fit_.mean(fit_.pronation_std_sum_deg, fit_.std_samples)) + "); gate " +
           fmt("%.2f", est.params().converged_std_deg) + " deg");
    } else {
      line("  residual ratio:   no estimate");
    }
    line(std::string("  estimator:        ") + (est.converged() ? "converged" : "not converged") + ", " +
         std::to_string(est.steps_total()) + " steps, " + std::to_string(est.restarts()) + " restarts, last hold " +
         to_string(est.last_hold()));
    std::string holds = "  hold reasons:     ";
    bool first = true;
    for (int i = 0; i < FitStats::kHoldReasons; ++i) {
      const uint64_t n = fit_.hold_ticks[static_cast<std::size_t>(i)];
      if (!n) continue;
      if (!first) holds += ", ";
      first = false;
      holds += std::string(to_string(static_cast<HoldReason>(i))) + " " + std::to_string(n) + " (" +
               fmt("%.1f", 100.0 * static_cast<double>(n) / static_cast<double>(std::max<uint64_t>(fit_.rows, 1))) +
               "%)";
    }
    if (first) holds += "none counted";
    line(holds);
  }
  if (have_truth_axes_) {
    std::string err = "  axis error:       ";
    if (!have_axes_) {
      err += "no estimate";
    } else {
      if (have_flexion_axis_true_) {
        err += "flexion " + fmt("%.3f", axis_error_deg(last_axes_out_.flexion_axis_upper, last_flexion_axis_true_)) + " deg";
      }
      if (have_pronation_axis_true_) {
        if (have_flexion_axis_true_) err += ", ";
        err += "pronation " + fmt("%.3f", axis_error_deg(last_axes_out_.pronation_axis_fore, last_pronation_axis_true_)) + " deg";
      }
    }
    line(err);
    std::string within = "  axes within 2 deg: ";
    if (axis_convergence_.within_now()) {
      within += "from t = " + fmt("%.3f", axis_convergence_.since_t_s()) + " s";
      if (s.motion_started) {
        within += " (" + fmt("%.3f", std::max(0.0, axis_convergence_.since_t_s() - s.motion_onset_t_s)) +
                  " s after motion onset)";
      }
      within += " to the end";
    } else {
      within += "never (not within at the end)";
    }
    line(within);
  }
  if (have_truth_angles_) {
    auto report = [&](const char* label, const AngleAccuracy& a) {
      std::string text = std::string("  ") + label + std::to_string(a.rows_with_angles) + " of " +
                         std::to_string(a.rows) + " rows with angles";
      if (a.flexion.count()) {
        text += "; flexion RMSE " + fmt("%.3f", a.flexion.rmse_deg()) + " deg (max " +
                fmt("%.3f", a.flexion.max_abs_deg()) + ")";
      }
      if (a.pronation.count()) {
        text += "; pronation RMSE " + fmt("%.3f", a.pronation.rmse_deg()) + " deg (max " +
                fmt("%.3f", a.pronation.max_abs_deg()) + ")";
      }
      line(text);
    };
    report("angles, tracking rows: ", tracking_accuracy_);
    report("angles, onset+10 s on: ", settled_accuracy_);
  }
  for (const std::string& text : recording::rom_text_lines(rom_.summary(), "  ")) line(text);
}

std::string Replay::summary_json() const {
  const TrackerSummary& s = tracker_->summary();
  JsonObject j;
  j.string("input", reader_->display_name());
  j.integer("samples", reader_->rows());
  j.integer("ticks", total_ticks());
  j.number("t_first_s", first_t_s_);
  j.number("t_last_s", last_t_s_);
  j.number("sample_rate_hz", sample_rate_hz_);
  j.integer("sample_rate_differences", rate_differences_);
  j.integer("skipped_nan_rows", reader_->skipped_rows());
  j.key("first_skipped_line");
  j.text += reader_->skipped_rows() ? std::to_string(reader_->first_skipped_line()) : "null";
  j.integer("tracker_skipped_samples", total_tracker_skipped());
  {
    std::string list = "[";
    for (std::size_t i = 0; i < warnings_.size(); ++i) {
      JsonObject w;
      w.string("check", warnings_[i].check);
      w.string("message", warnings_[i].message);
      if (i) list += ',';
      list += w.done();
    }
    list += ']';
    j.raw("warnings", list);
    j.raw("input_checks", checks_.json());
    j.boolean("last_line_truncated", reader_->last_line_truncated());
  }
  j.key("heading");
  j.text += "\"" + heading_label_ + "\"";
  j.string("heading_source", heading_origin_);
  j.integer("heading_source_switches", s.heading_source_switches);
  j.integer("constraint_heading_ticks", s.constraint_heading_ticks);
  j.boolean("magnetometer_handover", s.magnetometer_handover);
  j.number_or_null("magnetometer_handover_t_s", s.magnetometer_handover, s.magnetometer_handover_t_s);
  j.string("side", side_ == ArmSide::left ? "left" : "right");
  j.string("side_source", side_origin_);
  append_run_summary(j, *tracker_, rezeros_, have_last_out_ ? &last_out_ : nullptr,
                     have_axes_ ? &last_axes_out_ : nullptr, fit_);
  if (have_truth_axes_) {
    JsonObject t;
    t.number_or_null("flexion_axis_error_deg", have_axes_ && have_flexion_axis_true_,
                     axis_error_deg(last_axes_out_.flexion_axis_upper, last_flexion_axis_true_));
    t.number_or_null("pronation_axis_error_deg", have_axes_ && have_pronation_axis_true_,
                     axis_error_deg(last_axes_out_.pronation_axis_fore, last_pronation_axis_true_));
    t.number("threshold_deg", kAxisWithin_deg);
    t.boolean("within", axis_convergence_.within_now());
    t.number_or_null("within_since_t_s", axis_convergence_.within_now(), axis_convergence_.since_t_s());
    t.number_or_null("within_after_onset_s", axis_convergence_.within_now() && s.motion_started,
                     std::max(0.0, axis_convergence_.since_t_s() - s.motion_onset_t_s));
    j.raw("truth_axes", t.done());
  } else {
    j.raw("truth_axes", "null");
  }
  if (have_truth_angles_) {
    auto accuracy = [](const AngleAccuracy& a) {
      JsonObject o;
      o.integer("rows", a.rows);
      o.integer("rows_with_angles", a.rows_with_angles);
      o.number_or_null("flexion_rmse_deg", a.flexion.count() > 0, a.flexion.rmse_deg());
      o.number_or_null("flexion_max_abs_deg", a.flexion.count() > 0, a.flexion.max_abs_deg());
      o.number_or_null("pronation_rmse_deg", a.pronation.count() > 0, a.pronation.rmse_deg());
      o.number_or_null("pronation_max_abs_deg", a.pronation.count() > 0, a.pronation.max_abs_deg());
      return o.done();
    };
    JsonObject t;
    t.raw("tracking", accuracy(tracking_accuracy_));
    t.number("settled_after_onset_s", kSettledAfterOnset_s);
    t.raw("settled", accuracy(settled_accuracy_));
    j.raw("truth_angles", t.done());
  } else {
    j.raw("truth_angles", "null");
  }
  j.raw("rom", recording::rom_json(rom_.summary()));
  return j.done();
}

}  // namespace

int main(int argc, char** argv) {
  Options opt;
  const int rc = parse_args(argc, argv, opt);
  if (rc >= 0) return rc;
  Replay replay(opt);
  return replay.run();
}
