// elbow-sim: writes a simulated recording (docs/simulator.md) of an IMU pair across a 2-DoF elbow, with
// truth columns, in the recording CSV format (docs/recording-format.md). Never overwrites a file.
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "elbowcal/recording/output_guard.hpp"
#include "elbowcal/recording/recording_writer.hpp"
#include "elbowcal/sim/arm_simulator.hpp"

namespace {

using elbowcal::kDegPerRad;
using elbowcal::kRadPerDeg;
using elbowcal::sim::ArmSimulator;
using elbowcal::sim::MagDisturbance;
using elbowcal::sim::Sensor;
using elbowcal::sim::SimParams;

constexpr const char* kUsage =
    "usage: elbow-sim -o OUT.csv|- [options]\n"
    "  -o, --output PATH        recording to create ('-' = stdout); an existing file is never overwritten\n"
    "  --duration S             length in seconds (default 40)\n"
    "  --seed N                 random seed, unsigned 64-bit (default 1)\n"
    "  --rate HZ                sample rate (default 100)\n"
    "  --rest S                 still zero pose at the start (default 3)\n"
    "  --side left|right        arm side: sets the pronation truth sign (default right)\n"
    "  --no-mag                 write no magnetometer columns (6D recording)\n"
    "  --mag-noise UT           magnetometer noise std per sample in uT (default 0.3)\n"
    "  --gyro-noise-dps X       gyro noise std per sample in deg/s (default 0.1)\n"
    "  --gyro-bias-dps X        gyro bias bound per axis in deg/s (default 0.5)\n"
    "  --gyro-bias-walk X       gyro bias random walk in deg/s/sqrt(s) (default 0)\n"
    "  --acc-noise X            accelerometer noise std per sample in m/s^2 (default 0.03)\n"
    "  --speed X                motion speed factor, multiplies all frequencies (default 1)\n"
    "  --mag-disturbance upper|fore:START:DURATION:ANGLE_DEG[:up|east|north]\n"
    "                           rotate the field seen at one sensor by ANGLE_DEG about an ENU axis\n"
    "                           (default up: a pure heading error), smooth 1 s edges; repeatable (max 4)\n"
    "  --phase still|flexion-only|pronation-only:START:DURATION\n"
    "                           pause all motion, or the pronation, or the flexion, inside the window\n"
    "                           (smooth 1 s edges; after the start ramp); repeatable (max 4)\n"
    "  --soft-tissue-deg A      wobbling mounts (soft tissue, foam): each sensor rocks on its segment by a\n"
    "                           random rotation of RMS A deg per axis while the arm moves (default 0 = rigid;\n"
    "                           at most 10); truth angles exclude it\n"
    "  --soft-tissue-hz F       centre of the wobble's band, frequencies in [0.7F, 1.3F] Hz (default 10;\n"
    "                           at most 100, and 1.3F below half of --rate)\n"
    "  -h, --help               this text\n";

struct CliError {
  std::string message;
};

std::optional<double> parse_double(std::string_view s) {
  double v = 0.0;
  const char* first = s.data();
  const char* last = s.data() + s.size();
  if (first != last && *first == '+') ++first;
  const auto r = std::from_chars(first, last, v);
  if (r.ec != std::errc() || r.ptr != last || first == last || !std::isfinite(v)) return std::nullopt;
  return v;
}

std::optional<uint64_t> parse_u64(std::string_view s) {
  uint64_t v = 0;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  if (r.ec != std::errc() || r.ptr != s.data() + s.size() || s.empty()) return std::nullopt;
  return v;
}

std::string fmt(const char* format, double v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), format, v);
  return buf;
}

// A number with a range check; the error names the option and the bad value.
double number(const std::string& option, const std::string& value, double lo, double hi, bool lo_open) {
  const std::optional<double> v = parse_double(value);
  if (!v || *v < lo || *v > hi || (lo_open && *v == lo)) {
    throw CliError{option + ": expected a number in " + (lo_open ? "(" : "[") + fmt("%g", lo) + ", " +
                   fmt("%g", hi) + "], got '" + value + "'"};
  }
  return *v;
}

MagDisturbance parse_disturbance(const std::string& value) {
  std::vector<std::string> parts;
  std::size_t start = 0;
  for (;;) {
    const std::size_t colon = value.find(':', start);
    parts.push_back(value.substr(start, colon == std::string::npos ? std::string::npos : colon - start));
    if (colon == std::string::npos) break;
    start = colon + 1;
  }
  const std::string opt = "--mag-disturbance";
  if (parts.size() != 4 && parts.size() != 5) {
    throw CliError{opt + ": expected upper|fore:START:DURATION:ANGLE_DEG[:up|east|north], got '" + value + "'"};
  }
  MagDisturbance d;
  if (parts[0] == "upper") {
    d.sensor = Sensor::upper;
  } else if (parts[0] == "fore") {
    d.sensor = Sensor::fore;
  } else {
    throw CliError{opt + ": sensor must be 'upper' or 'fore', got '" + parts[0] + "'"};
  }
  d.start_s = number(opt + " START", parts[1], 0.0, 1e6, false);
  d.duration_s = number(opt + " DURATION", parts[2], 0.0, 1e6, true);
  d.angle_deg = number(opt + " ANGLE_DEG", parts[3], -180.0, 180.0, false);
  d.edge_s = 1.0;
  if (parts.size() == 5) {
    if (parts[4] == "up") {
      d.axis_enu = elbowcal::Vec3::UnitZ();
    } else if (parts[4] == "east") {
      d.axis_enu = elbowcal::Vec3::UnitX();
    } else if (parts[4] == "north") {
      d.axis_enu = elbowcal::Vec3::UnitY();
    } else {
      throw CliError{opt + ": axis must be up, east or north, got '" + parts[4] + "'"};
    }
  }
  return d;
}

elbowcal::sim::MotionPhase parse_phase(const std::string& value) {
  const std::string opt = "--phase";
  std::vector<std::string> parts;
  std::size_t start = 0;
  for (;;) {
    const std::size_t colon = value.find(':', start);
    parts.push_back(value.substr(start, colon == std::string::npos ? std::string::npos : colon - start));
    if (colon == std::string::npos) break;
    start = colon + 1;
  }
  if (parts.size() != 3) {
    throw CliError{opt + ": expected still|flexion-only|pronation-only:START:DURATION, got '" + value + "'"};
  }
  elbowcal::sim::MotionPhase ph;
  if (parts[0] == "still") {
    ph.kind = elbowcal::sim::PhaseKind::still;
  } else if (parts[0] == "flexion-only") {
    ph.kind = elbowcal::sim::PhaseKind::flexion_only;
  } else if (parts[0] == "pronation-only") {
    ph.kind = elbowcal::sim::PhaseKind::pronation_only;
  } else {
    throw CliError{opt + ": kind must be still, flexion-only or pronation-only, got '" + parts[0] + "'"};
  }
  ph.start_s = number(opt + " START", parts[1], 0.0, 1e6, false);
  ph.duration_s = number(opt + " DURATION", parts[2], 0.0, 1e6, true);
  ph.edge_s = 1.0;
  return ph;
}

const char* axis_name(const elbowcal::Vec3& a) {
  if (a == elbowcal::Vec3::UnitX()) return "east";
  if (a == elbowcal::Vec3::UnitY()) return "north";
  return "up";
}

std::string vec_text(const elbowcal::Vec3& v, double scale = 1.0) {
  char buf[128];
  std::snprintf(buf, sizeof(buf), "[%+.6f, %+.6f, %+.6f]", v.x() * scale, v.y() * scale, v.z() * scale);
  return buf;
}

struct Options {
  std::string output;
  SimParams params;
  bool rest_given = false;  ///< --rest was given (the default 3 s may exceed a short --duration)
};

Options parse(int argc, char** argv, bool& help) {
  Options o;
  help = false;
  std::vector<std::string> args(argv + 1, argv + argc);
  for (std::size_t i = 0; i < args.size(); ++i) {
    std::string name = args[i];
    std::optional<std::string> inline_value;
    if (name.rfind("--", 0) == 0) {
      const std::size_t eq = name.find('=');
      if (eq != std::string::npos) {
        inline_value = name.substr(eq + 1);
        name = name.substr(0, eq);
      }
    }
    auto value = [&]() -> std::string {
      if (inline_value) return *inline_value;
      if (i + 1 >= args.size()) throw CliError{name + ": missing value"};
      return args[++i];
    };
    auto no_value = [&]() {
      if (inline_value) throw CliError{name + ": takes no value"};
    };
    SimParams& p = o.params;
    if (name == "-h" || name == "--help") {
      help = true;
      return o;
    } else if (name == "-o" || name == "--output") {
      o.output = value();
      if (o.output.empty()) throw CliError{name + ": empty path"};
    } else if (name == "--duration") {
      p.duration_s = number(name, value(), 0.0, 1e6, true);
    } else if (name == "--seed") {
      const std::string v = value();
      const std::optional<uint64_t> seed = parse_u64(v);
      if (!seed) throw CliError{name + ": expected an unsigned 64-bit integer, got '" + v + "'"};
      p.seed = *seed;
    } else if (name == "--rate") {
      p.rate_hz = number(name, value(), 1.0, 10000.0, false);
    } else if (name == "--rest") {
      p.rest_s = number(name, value(), 0.0, 1e6, false);
      o.rest_given = true;
    } else if (name == "--side") {
      const std::string v = value();
      if (v == "right") {
        p.side = elbowcal::ArmSide::right;
      } else if (v == "left") {
        p.side = elbowcal::ArmSide::left;
      } else {
        throw CliError{name + ": expected 'left' or 'right', got '" + v + "'"};
      }
    } else if (name == "--no-mag") {
      no_value();
      p.mag_enabled = false;
    } else if (name == "--mag-noise") {
      p.noise.mag_noise_uT = number(name, value(), 0.0, 1000.0, false);
    } else if (name == "--gyro-noise-dps") {
      p.noise.gyro_noise_rad_s = number(name, value(), 0.0, 100.0, false) * kRadPerDeg;
    } else if (name == "--gyro-bias-dps") {
      p.noise.gyro_bias_max_rad_s = number(name, value(), 0.0, 100.0, false) * kRadPerDeg;
    } else if (name == "--gyro-bias-walk") {
      p.noise.gyro_bias_walk_rad_s_sqrt_s = number(name, value(), 0.0, 10.0, false) * kRadPerDeg;
    } else if (name == "--acc-noise") {
      p.noise.acc_noise_m_s2 = number(name, value(), 0.0, 100.0, false);
    } else if (name == "--speed") {
      p.motion.speed = number(name, value(), 0.0, 10.0, true);
    } else if (name == "--soft-tissue-deg") {
      p.soft_tissue.amplitude_deg = number(name, value(), 0.0, 10.0, false);
    } else if (name == "--soft-tissue-hz") {
      p.soft_tissue.centre_hz = number(name, value(), 0.0, 100.0, true);
    } else if (name == "--mag-disturbance") {
      if (p.mag_disturbance_count >= elbowcal::sim::kMaxMagDisturbances) {
        throw CliError{name + ": at most " + std::to_string(elbowcal::sim::kMaxMagDisturbances) + " disturbances"};
      }
      p.mag_disturbances[p.mag_disturbance_count++] = parse_disturbance(value());
    } else if (name == "--phase") {
      if (p.motion.phase_count >= elbowcal::sim::kMaxMotionPhases) {
        throw CliError{name + ": at most " + std::to_string(elbowcal::sim::kMaxMotionPhases) + " phases"};
      }
      p.motion.phases[p.motion.phase_count++] = parse_phase(value());
    } else if (!name.empty() && name[0] == '-' && name != "-") {
      throw CliError{"unknown option '" + name + "'"};
    } else {
      throw CliError{"unexpected argument '" + name + "' (the output is given with -o)"};
    }
  }
  if (o.output.empty()) throw CliError{"missing -o OUT.csv (use '-o -' for stdout)"};
  if (o.rest_given && o.params.rest_s > o.params.duration_s) {
    throw CliError{std::string("--rest ") + fmt("%g", o.params.rest_s) + " s is longer than --duration " +
                   fmt("%g", o.params.duration_s) + " s (the still zero pose is part of the recording)"};
  }
  const elbowcal::sim::SoftTissueParams& st = o.params.soft_tissue;
  if (st.amplitude_deg > 0.0 && st.centre_hz * (1.0 + st.relative_bandwidth) >= 0.5 * o.params.rate_hz) {
    std::string msg = "--soft-tissue-hz ";
    msg += fmt("%g", st.centre_hz);
    msg += ": the band reaches ";
    msg += fmt("%g", st.centre_hz * (1.0 + st.relative_bandwidth));
    msg += " Hz, not below half of --rate ";
    msg += fmt("%g", o.params.rate_hz);
    msg += " Hz (the samples would alias it)";
    throw CliError{msg};
  }
  const std::string invalid = elbowcal::sim::validate(o.params);
  if (!invalid.empty()) throw CliError{"invalid parameters: " + invalid};
  return o;
}

std::vector<std::string> header_comments(const SimParams& p, const ArmSimulator& sim) {
  std::vector<std::string> c;
  c.push_back("elbowcal recording, simulated by elbow-sim (docs/simulator.md)");
  c.push_back("seed=" + std::to_string(p.seed) + " side=" + (p.side == elbowcal::ArmSide::right ? "right" : "left") +
              " rate_hz=" + fmt("%g", p.rate_hz) + " duration_s=" + fmt("%g", p.duration_s) +
              " rest_s=" + fmt("%g", p.rest_s) + " speed=" + fmt("%g", p.motion.speed));
  c.push_back("gyro_noise_dps=" + fmt("%g", p.noise.gyro_noise_rad_s * kDegPerRad) +
              " gyro_bias_dps=" + fmt("%g", p.noise.gyro_bias_max_rad_s * kDegPerRad) +
              " gyro_bias_walk_dps_sqrt_s=" + fmt("%g", p.noise.gyro_bias_walk_rad_s_sqrt_s * kDegPerRad) +
              " acc_noise_m_s2=" + fmt("%g", p.noise.acc_noise_m_s2) + " mag=" + (p.mag_enabled ? "on" : "off") +
              " mag_noise_uT=" + fmt("%g", p.noise.mag_noise_uT));
  for (std::size_t i = 0; i < p.mag_disturbance_count; ++i) {
    const MagDisturbance& d = p.mag_disturbances[i];
    c.push_back(std::string("mag_disturbance=") + elbowcal::sim::to_string(d.sensor) + ":" + fmt("%g", d.start_s) +
                ":" + fmt("%g", d.duration_s) + ":" + fmt("%g", d.angle_deg) + ":" + axis_name(d.axis_enu));
  }
  for (std::size_t i = 0; i < p.motion.phase_count; ++i) {
    const elbowcal::sim::MotionPhase& ph = p.motion.phases[i];
    c.push_back(std::string("phase=") + elbowcal::sim::to_string(ph.kind) + ":" + fmt("%g", ph.start_s) + ":" +
                fmt("%g", ph.duration_s));
  }
  if (p.soft_tissue.amplitude_deg > 0.0) {  // only when on: rigid recordings keep their bytes
    std::string line = "soft_tissue_deg=";
    line += fmt("%g", p.soft_tissue.amplitude_deg);
    line += " soft_tissue_hz=";
    line += fmt("%g", p.soft_tissue.centre_hz);
    line += " soft_tissue_relative_bandwidth=";
    line += fmt("%g", p.soft_tissue.relative_bandwidth);
    c.push_back(line);
  }
  c.push_back("zero_pose flexion_joint_deg=" + fmt("%.3f", sim.model().flexion_zero_rad * kDegPerRad) +
              " pronation_joint_deg=" + fmt("%.3f", sim.model().pronation_zero_rad * kDegPerRad));
  return c;
}

}  // namespace

int main(int argc, char** argv) {
  Options opts;
  try {
    bool help = false;
    opts = parse(argc, argv, help);
    if (help) {
      std::fputs(kUsage, stdout);
      return 0;
    }
  } catch (const CliError& e) {
    std::fprintf(stderr, "elbow-sim: %s (see elbow-sim --help)\n", e.message.c_str());
    return 2;
  }

  ArmSimulator sim(opts.params);
  elbowcal::recording::RecordingColumns columns;
  columns.mag_upper = opts.params.mag_enabled;
  columns.mag_fore = opts.params.mag_enabled;
  columns.truth_angles = true;
  columns.truth_axes = true;
  columns.flexion_axis_true = sim.flexion_axis_imu1();
  columns.pronation_axis_true = sim.pronation_axis_imu2();
  columns.comments = header_comments(opts.params, sim);

  elbowcal::recording::RecordingWriter writer;
  std::string error;
  elbowcal::recording::install_output_guard();  // SIGINT/SIGTERM mid-run: the partial file is removed
  if (!writer.open(opts.output, columns, error)) {
    std::fprintf(stderr, "elbow-sim: %s\n", error.c_str());
    return 1;
  }
  const bool to_file = opts.output != "-";
  if (to_file) elbowcal::recording::guard_output(opts.output);
  // A failed run leaves no file: the output exists exactly when the run succeeded.
  auto fail = [&](const std::string& message) {
    std::string ignored;
    writer.close(ignored);
    if (to_file && std::remove(opts.output.c_str()) == 0) {
      std::fprintf(stderr, "elbow-sim: %s (partial %s removed)\n", message.c_str(), opts.output.c_str());
    } else {
      std::fprintf(stderr, "elbow-sim: %s\n", message.c_str());
    }
    elbowcal::recording::release_outputs();
    return 1;
  };
  elbowcal::sim::SimSample s;
  while (sim.next(s)) {
    const elbowcal::recording::TruthAngles truth{s.truth.flexion_true_deg, s.truth.pronation_true_deg};
    if (!writer.write(s.imu, truth, error)) return fail(error);
  }
  if (!writer.close(error)) return fail(error);
  elbowcal::recording::release_outputs();

  const SimParams& p = opts.params;
  std::fprintf(stderr, "elbow-sim: wrote %zu samples (%g s at %g Hz, %s) to %s\n", sim.sample_count(), p.duration_s,
               p.rate_hz, p.mag_enabled ? "9D" : "6D, no mag", writer.path().c_str());
  std::fprintf(stderr, "  seed %llu, side %s, speed %g, rest %g s\n", static_cast<unsigned long long>(p.seed),
               p.side == elbowcal::ArmSide::right ? "right" : "left", p.motion.speed, p.rest_s);
  std::fprintf(stderr, "  true flexion axis (IMU1):   %s\n", vec_text(sim.flexion_axis_imu1()).c_str());
  std::fprintf(stderr, "  true pronation axis (IMU2): %s\n", vec_text(sim.pronation_axis_imu2()).c_str());
  std::fprintf(stderr, "  gyro bias%s IMU1 %s deg/s, IMU2 %s deg/s\n",
               p.noise.gyro_bias_walk_rad_s_sqrt_s > 0.0 ? " (at the end; random walk on)" : "",
               vec_text(sim.noise_upper().gyro_bias_rad_s(), kDegPerRad).c_str(),
               vec_text(sim.noise_fore().gyro_bias_rad_s(), kDegPerRad).c_str());
  for (std::size_t i = 0; i < p.mag_disturbance_count; ++i) {
    const MagDisturbance& d = p.mag_disturbances[i];
    std::fprintf(stderr, "  mag disturbance at %s: %g..%g s, %g deg about %s\n", elbowcal::sim::to_string(d.sensor),
                 d.start_s, d.start_s + d.duration_s, d.angle_deg, axis_name(d.axis_enu));
  }
  if (p.soft_tissue.amplitude_deg > 0.0) {
    std::fprintf(stderr, "  soft tissue: %g deg RMS per axis, %g..%g Hz\n", p.soft_tissue.amplitude_deg,
                 p.soft_tissue.centre_hz * (1.0 - p.soft_tissue.relative_bandwidth),
                 p.soft_tissue.centre_hz * (1.0 + p.soft_tissue.relative_bandwidth));
  }
  for (std::size_t i = 0; i < p.motion.phase_count; ++i) {
    const elbowcal::sim::MotionPhase& ph = p.motion.phases[i];
    std::fprintf(stderr, "  phase %s: %g..%g s\n", elbowcal::sim::to_string(ph.kind), ph.start_s,
                 ph.start_s + ph.duration_s);
  }
  return 0;
}
