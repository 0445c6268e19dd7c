// elbow-convert: turns the files people already have into elbowcal's recording CSV: Movella DOT
// exports (one file per sensor) and generic delimited files with the columns and units named by
// options. Pairs the two IMUs by time, resampling where their sample times differ. Never overwrites;
// a failed or interrupted run leaves no output. Formats, options and the method: docs/convert.md.
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "elbowcal/convert/generic_csv.hpp"
#include "elbowcal/convert/movella_dot.hpp"
#include "elbowcal/convert/pairing.hpp"
#include "elbowcal/convert/text_table.hpp"
#include "elbowcal/recording/output_guard.hpp"
#include "elbowcal/recording/recording_writer.hpp"
#include "elbowcal/recording/unit_options.hpp"

namespace {

using namespace elbowcal;
using namespace elbowcal::convert;

constexpr int kExitOk = 0;
constexpr int kExitInput = 1;
constexpr int kExitUsage = 2;

constexpr const char* kUsage =
    "usage: elbow-convert dot UPPER.csv FORE.csv -o RECORDING.csv [--rate HZ] [--align-start] [--no-mag]\n"
    "                     [--quiet]\n"
    "       elbow-convert csv INPUT.csv [INPUT2.csv] -o RECORDING.csv --time COL [--time2 COL]\n"
    "                     --gyr1 X,Y,Z --acc1 X,Y,Z --gyr2 X,Y,Z --acc2 X,Y,Z [--mag1 X,Y,Z] [--mag2 X,Y,Z]\n"
    "                     [--gyro-unit rad/s|deg/s] [--acc-unit m/s2|g] [--time-unit s|ms|us]\n"
    "                     [--delimiter C|tab] [--skip-lines N] [--rate HZ] [--align-start] [--quiet]\n"
    "\n"
    "Writes an elbowcal recording (docs/recording-format.md): t in s from 0, IMU1 = upper arm, IMU2 =\n"
    "forearm, gyro in rad/s, accelerometer in m/s^2, magnetometer in the input's unit.\n"
    "\n"
    "  dot UPPER.csv FORE.csv  Movella DOT CSV exports (SDK or app), one per sensor: SampleTimeFine (us,\n"
    "                       32-bit, unwrapped), Acc_X..Z (m/s^2), Gyr_X..Z (deg/s), Mag_X..Z (a.u.,\n"
    "                       if present). The sensors must have been synchronized (SyncStatus Synced)\n"
    "                       or started together (--align-start)\n"
    "  csv INPUT.csv [INPUT2.csv]  a delimited file with a header row; '#' lines and blank lines are\n"
    "                       skipped. One file holds both IMUs, or INPUT.csv the upper arm (--gyr1,\n"
    "                       --acc1, --mag1) and INPUT2.csv the forearm (--gyr2, --acc2, --mag2)\n"
    "  -o RECORDING.csv     the recording to create ('-' = stdout); an existing file is never overwritten\n"
    "  --time COL           the time column's header name (both files; --time2 names the second's)\n"
    "  --gyr1/--acc1/--mag1 X,Y,Z   IMU1's columns by header name; --gyr2/--acc2/--mag2 IMU2's\n"
    "%s"
    "  --delimiter C|tab    the field delimiter (default ','; e.g. ';' or tab)\n"
    "  --skip-lines N       skip the first N lines before looking for the header (default 0)\n"
    "  --rate HZ            resample both IMUs onto a uniform grid at HZ (default: the upper IMU's own\n"
    "                       sample times, the forearm interpolated onto them)\n"
    "  --align-start        shift the forearm's clock so both start together (sensors not synchronized)\n"
    "  --no-mag             leave the magnetometer out (6D recording)\n"
    "  --quiet              no summary on stderr (warnings and errors are still printed)\n"
    "  -h, --help           this text\n"
    "\n"
    "Pairing: only the common time span is kept; the other IMU is linearly interpolated onto the time\n"
    "base, never across a gap (max(0.5 s, 10 periods)): the recording keeps the gap. Mismatched rates,\n"
    "missing samples and gaps are reported. Bad input: an error naming file, line and column.\n"
    "exit codes: 0 ok, 1 input/output error, 2 usage error\n";

void print_usage(std::FILE* to) { std::fprintf(to, kUsage, recording::kUnitOptionsUsage); }

enum class Mode { none, dot, csv };

struct Options {
  Mode mode = Mode::none;
  std::vector<std::string> inputs;
  std::string output;
  bool have_output = false;
  PairingOptions pairing;
  bool use_mag = true;
  bool quiet = false;
  // csv
  std::string time_column, time_column2;
  bool have_gyr[2] = {false, false}, have_acc[2] = {false, false};
  SensorColumns columns[2];
  GenericOptions generic;
  bool csv_only_option_given = false;
  std::string csv_only_option;
};

int usage_error(const std::string& message) {
  std::fprintf(stderr, "elbow-convert: %s\n", message.c_str());
  print_usage(stderr);
  return kExitUsage;
}

/// Returns -1 on success, else the exit code.
int parse_args(int argc, char** argv, Options& opt) {
  for (int i = 1; i < argc; ++i) {
    const std::string_view arg = argv[i];
    std::string v;
    auto value = [&]() -> bool {
      if (i + 1 >= argc) return false;
      v = argv[++i];
      return true;
    };
    auto needs = [&](const char* what) {
      std::string m(arg);
      m += " needs ";
      m += what;
      return usage_error(m);
    };
    auto csv_only = [&]() {
      if (!opt.csv_only_option_given) opt.csv_only_option = std::string(arg);
      opt.csv_only_option_given = true;
    };
    if (arg == "-h" || arg == "--help") {
      print_usage(stdout);
      return kExitOk;
    } else if (i == 1 && (arg == "dot" || arg == "csv")) {
      opt.mode = arg == "dot" ? Mode::dot : Mode::csv;
    } else if (arg == "-o" || arg == "--output") {
      if (!value() || v.empty()) return needs("a file name");
      if (opt.have_output) return usage_error("-o given twice");
      opt.have_output = true;
      opt.output = v;
    } else if (arg == "--rate") {
      if (!value()) return needs("a rate in Hz");
      const std::optional<double> r = parse_number(v);
      if (!r || *r < 1.0 || *r > 10000.0) {
        std::string m("--rate must be a number of Hz in [1, 10000], not \"");
        m += v;
        m += '"';
        return usage_error(m);
      }
      opt.pairing.rate_hz = *r;
    } else if (arg == "--align-start") {
      opt.pairing.align_start = true;
    } else if (arg == "--no-mag") {
      opt.use_mag = false;
    } else if (arg == "--quiet" || arg == "-q") {
      opt.quiet = true;
    } else if (recording::is_unit_option(arg)) {
      csv_only();
      std::string error;
      const bool has_value = value();
      if (!recording::apply_unit_option(arg, has_value ? &v : nullptr, opt.generic.units, error)) {
        return usage_error(error);
      }
    } else if (arg == "--time" || arg == "--time2") {
      csv_only();
      if (!value() || v.empty()) return needs("a column name");
      (arg == "--time" ? opt.time_column : opt.time_column2) = v;
    } else if (arg == "--gyr1" || arg == "--acc1" || arg == "--mag1" || arg == "--gyr2" || arg == "--acc2" ||
               arg == "--mag2") {
      csv_only();
      const int imu = arg.back() == '1' ? 0 : 1;
      const std::string_view kind = arg.substr(2, 3);
      std::array<std::string, 3>& target = kind == "gyr"   ? opt.columns[imu].gyr
                                           : kind == "acc" ? opt.columns[imu].acc
                                                           : opt.columns[imu].mag;
      if (!value() || !parse_column_triple(v, target)) {
        std::string m(arg);
        m += " needs three column names X,Y,Z, not \"";
        m += v;
        m += '"';
        return usage_error(m);
      }
      if (kind == "gyr") opt.have_gyr[imu] = true;
      if (kind == "acc") opt.have_acc[imu] = true;
      if (kind == "mag") opt.columns[imu].has_mag = true;
    } else if (arg == "--delimiter") {
      csv_only();
      if (!value()) return needs("a character or tab");
      if (v == "tab" || v == "\\t" || v == "\t") {
        opt.generic.delimiter = '\t';
      } else if (v.size() == 1 && v != "\"" && v != "#") {
        opt.generic.delimiter = v[0];
      } else {
        std::string m("--delimiter must be one character or tab, not \"");
        m += v;
        m += '"';
        return usage_error(m);
      }
    } else if (arg == "--skip-lines") {
      csv_only();
      if (!value()) return needs("a number of lines");
      const std::optional<double> n = parse_number(v);
      if (!n || *n < 0 || *n != std::floor(*n) || *n > 1e9) {
        std::string m("--skip-lines must be a whole number >= 0, not \"");
        m += v;
        m += '"';
        return usage_error(m);
      }
      opt.generic.skip_lines = static_cast<std::size_t>(*n);
    } else if (arg.size() > 1 && arg.front() == '-') {
      std::string m("unknown option \"");
      m += arg;
      m += '"';
      return usage_error(m);
    } else {
      opt.inputs.emplace_back(arg);
    }
  }
  if (opt.mode == Mode::none) return usage_error("the first argument must be the input format: dot or csv");
  if (!opt.have_output) return usage_error("no output: give -o RECORDING.csv ('-o -' for stdout)");
  if (opt.mode == Mode::dot) {
    if (opt.inputs.size() != 2) return usage_error("dot needs two files: UPPER.csv (IMU1) and FORE.csv (IMU2)");
    if (opt.csv_only_option_given) {
      std::string m = opt.csv_only_option;
      m += " is for csv; a Movella DOT export names its columns and units itself (SampleTimeFine in us, Acc_* in "
           "m/s^2, Gyr_* in deg/s)";
      return usage_error(m);
    }
  } else {
    if (opt.inputs.empty() || opt.inputs.size() > 2) return usage_error("csv needs one or two input files");
    if (opt.time_column.empty()) return usage_error("csv needs --time COL (the time column's header name)");
    if (!opt.time_column2.empty() && opt.inputs.size() != 2) return usage_error("--time2 is for a second input file");
    for (int imu = 0; imu < 2; ++imu) {
      if (!opt.have_gyr[imu] || !opt.have_acc[imu]) {
        std::string m("csv needs --gyr");
        m += imu ? "2" : "1";
        m += " X,Y,Z and --acc";
        m += imu ? "2" : "1";
        m += " X,Y,Z (IMU";
        m += imu ? "2, forearm)" : "1, upper arm)";
        return usage_error(m);
      }
      if (!opt.use_mag) opt.columns[imu].has_mag = false;
    }
  }
  for (const std::string& in : opt.inputs) {
    if (opt.output != "-" && in == opt.output) return usage_error("the output names an input file");
  }
  return -1;
}

void warn(const std::string& message) { std::fprintf(stderr, "elbow-convert: warning: %s\n", message.c_str()); }

int input_error(const std::string& message) {
  std::fprintf(stderr, "elbow-convert: %s\n", message.c_str());
  return kExitInput;
}

std::string fmt(const char* format, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

struct Inputs {
  ImuSeries upper;
  ImuSeries fore;
  std::vector<std::string> comments;  ///< for the recording's header
};

int read_dot_inputs(const Options& opt, Inputs& in) {
  DotFile files[2];
  std::vector<std::string> warnings;
  DotOptions dot_options;
  dot_options.use_mag = opt.use_mag;
  for (int k = 0; k < 2; ++k) {
    std::string error;
    if (!read_dot(opt.inputs[static_cast<std::size_t>(k)], dot_options, files[k], error, warnings)) {
      for (const std::string& w : warnings) warn(w);
      return input_error(error);
    }
  }
  for (const std::string& w : warnings) warn(w);
  const int64_t offset_us = put_on_clock_of(files[0], files[1]);
  for (int k = 0; k < 2; ++k) {
    const DotFile& f = files[k];
    if (!opt.pairing.align_start && f.sync_status == "Un-synced") {
      std::string w = f.series.file;
      w += ": SyncStatus Un-synced: the sensors' clocks are independent, so pairing by SampleTimeFine is "
           "right only if they were synchronized some other way (--align-start pairs by the first samples)";
      warn(w);
    }
    std::string c = k ? "IMU2 (forearm): " : "IMU1 (upper arm): ";
    c += f.series.file;
    for (const std::string& n : f.series.notes) {
      c += ", ";
      c += n;
    }
    in.comments.push_back(c);
    if (f.wraps && !opt.quiet) {
      std::string note = f.series.file;
      note += ": SampleTimeFine wrapped ";
      note += std::to_string(f.wraps);
      note += f.wraps == 1 ? " time" : " times";
      note += " (2^32 us), the first at line ";
      note += std::to_string(f.first_wrap_line);
      note += "; unwrapped";
      std::fprintf(stderr, "elbow-convert: %s\n", note.c_str());
    }
  }
  {
    std::string c = "clock: SampleTimeFine, IMU2's first sample ";
    c += std::to_string(offset_us);
    c += " us after IMU1's (";
    c += std::to_string(files[0].first_sample_time_fine_us);
    c += " us)";
    in.comments.push_back(c);
  }
  in.upper = std::move(files[0].series);
  in.fore = std::move(files[1].series);
  return kExitOk;
}

int read_csv_inputs(const Options& opt, Inputs& in) {
  std::vector<std::string> warnings;
  std::string error;
  std::vector<ImuSeries> series;
  if (opt.inputs.size() == 1) {
    if (!read_generic(opt.inputs[0], opt.time_column, {opt.columns[0], opt.columns[1]}, opt.generic, series, error,
                      warnings)) {
      for (const std::string& w : warnings) warn(w);
      return input_error(error);
    }
    in.upper = std::move(series[0]);
    in.fore = std::move(series[1]);
  } else {
    for (int k = 0; k < 2; ++k) {
      const std::string& time = k && !opt.time_column2.empty() ? opt.time_column2 : opt.time_column;
      if (!read_generic(opt.inputs[static_cast<std::size_t>(k)], time, {opt.columns[k]}, opt.generic, series, error,
                        warnings)) {
        for (const std::string& w : warnings) warn(w);
        return input_error(error);
      }
      (k ? in.fore : in.upper) = std::move(series[0]);
    }
  }
  for (const std::string& w : warnings) warn(w);
  std::string units = "units as read: time ";
  units += recording::to_string(opt.generic.units.time);
  units += ", gyro ";
  units += recording::to_string(opt.generic.units.gyro);
  units += ", accelerometer ";
  units += recording::to_string(opt.generic.units.acc);
  in.comments.push_back(std::string("input: ") + opt.inputs[0] + (opt.inputs.size() > 1 ? " (IMU1), " : " (both IMUs)") +
                        (opt.inputs.size() > 1 ? opt.inputs[1] + " (IMU2)" : std::string()));
  in.comments.push_back(units);
  return kExitOk;
}

int run(const Options& opt) {
  Inputs in;
  const int rc = opt.mode == Mode::dot ? read_dot_inputs(opt, in) : read_csv_inputs(opt, in);
  if (rc != kExitOk) return rc;
  PairingResult paired;
  std::string error;
  if (!pair_series(in.upper, in.fore, opt.pairing, paired, error)) return input_error(error);
  for (const std::string& w : paired.warnings) warn(w);

  recording::RecordingColumns columns;
  columns.mag_upper = in.upper.has_mag;
  columns.mag_fore = in.fore.has_mag;
  columns.comments.push_back(opt.mode == Mode::dot ? "elbowcal recording, converted by elbow-convert from Movella DOT exports"
                                                   : "elbowcal recording, converted by elbow-convert from a generic CSV");
  for (const std::string& c : in.comments) columns.comments.push_back(c);
  {
    std::string t0 = "t = 0 at ";
    t0 += fmt("%.6f", paired.t0_s);
    t0 += opt.mode == Mode::dot ? " s after IMU1's first sample (SampleTimeFine, unwrapped)" : " s of the time column ";
    if (opt.mode != Mode::dot) t0 += in.upper.time_column;
    columns.comments.push_back(t0);
  }
  for (const std::string& n : paired.notes) columns.comments.push_back(n);
  for (std::string& c : columns.comments) {
    for (char& ch : c) {
      if (ch == '\n' || ch == '\r') ch = ' ';
    }
  }

  recording::install_output_guard();  // SIGINT/SIGTERM mid-run: the partial file is removed
  recording::RecordingWriter writer;
  if (!writer.open(opt.output, columns, error)) return input_error(error);
  const bool to_file = opt.output != "-";
  if (to_file) recording::guard_output(opt.output);
  auto fail = [&](const std::string& message) {
    std::string ignored;
    writer.close(ignored);
    if (to_file && std::remove(opt.output.c_str()) == 0) {
      std::fprintf(stderr, "elbow-convert: %s (partial %s removed)\n", message.c_str(), opt.output.c_str());
    } else {
      std::fprintf(stderr, "elbow-convert: %s\n", message.c_str());
    }
    recording::release_outputs();
    return kExitInput;
  };
  for (const PairedSample& row : paired.rows) {
    if (!writer.write(row, std::nullopt, error)) return fail(error);
  }
  if (!writer.close(error)) return fail(error);
  recording::release_outputs();

  if (!opt.quiet) {
    const PairedSample& last = paired.rows.back();
    std::fprintf(stderr, "elbow-convert: wrote %zu rows (t 0 .. %.3f s, %s) to %s\n", paired.rows.size(), last.t_s,
                 columns.mag_upper && columns.mag_fore ? "9D" : columns.mag_upper || columns.mag_fore ? "mag on one IMU" : "6D",
                 to_file ? opt.output.c_str() : "stdout");
    std::fprintf(stderr, "  IMU1 (upper arm): %s, %zu samples, %.3f Hz\n", in.upper.file.c_str(), in.upper.samples.size(),
                 paired.upper_rate_hz);
    std::fprintf(stderr, "  IMU2 (forearm):   %s, %zu samples, %.3f Hz\n", in.fore.file.c_str(), in.fore.samples.size(),
                 paired.fore_rate_hz);
    for (const std::string& n : paired.notes) std::fprintf(stderr, "  %s\n", n.c_str());
    if (!paired.warnings.empty()) std::fprintf(stderr, "  warnings: %zu (above)\n", paired.warnings.size());
  }
  return kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  Options opt;
  const int rc = parse_args(argc, argv, opt);
  if (rc >= 0) return rc;
  return run(opt);
}
