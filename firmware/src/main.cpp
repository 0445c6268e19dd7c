// elbowd: the elbow-angle daemon. See docs/firmware.md.
#include <arpa/inet.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <string>

#include "elbowcal/firmware/board.hpp"
#include "elbowcal/firmware/config.hpp"
#include "elbowcal/firmware/daemon.hpp"
#include "elbowcal/firmware/http_server.hpp"
#include "elbowcal/firmware/mount.hpp"
#include "elbowcal/firmware/mount_check.hpp"
#include "elbowcal/firmware/pairing.hpp"

namespace {

using namespace elbowcal::firmware;

constexpr int kExitOk = 0;
constexpr int kExitRuntime = 1;
constexpr int kExitUsage = 2;
constexpr const char* kDefaultConfigPath = "/etc/elbowd/elbowd.toml";

void print_usage(std::FILE* f) {
  std::fprintf(f,
               "usage: elbowd [--config FILE] [output options]            run on the board\n"
               "       elbowd --simulate [--duration S] [--seed N] [--speed X] [--config FILE] [output options]\n"
               "       elbowd --check-config FILE                         validate FILE, exit 0 (valid) or 1\n"
               "       elbowd --check-mounting [--duration S] [--config FILE] [--simulate ...]\n"
               "                          turn the board by hand; report whether each magnetometer and\n"
               "                          accelerometer agrees with its gyro (exit 0) or not (exit 1)\n"
               "options:\n"
               "  --config FILE      TOML configuration (default %s; --simulate: built-in defaults)\n"
               "  --simulate         run on register-level chip models fed by the arm simulator\n"
               "  --duration S       stop after S seconds of (simulated) time (default: until SIGTERM/SIGINT)\n"
               "  --seed N           simulator seed (default 1)\n"
               "  --speed X          simulated seconds per real second, (0, 1000] (default 1 = real time)\n"
               "  --sim-mag-mount AXES  simulated board: the LIS3MDLs sit rotated, e.g. \"y,-x,z\" (v_board = M v_chip)\n"
               "  --sim-soft-tissue-deg A  simulated board: the sensors wobble on their segments (soft tissue),\n"
               "                     A deg RMS per axis at 10 Hz, [0, 10] (default 0: rigid)\n"
               "  --check-mounting   see above; default --duration 30; with --simulate on a manual clock\n"
               "  --stdout FORMAT    csv | json | none (overrides output.stdout)\n"
               "  --full-precision   numbers in the shortest form that reads back bit-exactly\n"
               "  --raw-log PATH     write the raw-data log to PATH (must not exist)\n"
               "  --no-raw-log       no raw-data log\n"
               "  --udp ADDR:PORT    also send JSON datagrams to ADDR:PORT (overrides output.udp*)\n"
               "  --http [ADDR:]PORT serve the live view on loopback (127.x.x.x; PORT alone: 127.0.0.1;\n"
               "                     overrides output.http; another address only in the config)\n"
               "  --no-realtime      do not try SCHED_FIFO / mlockall\n"
               "  --quiet            no summary on stderr at exit\n"
               "signals: SIGUSR1 re-zero; SIGTERM, SIGINT stop cleanly (all outputs flushed)\n",
               kDefaultConfigPath);
}

int usage_error(const std::string& message) {
  std::fprintf(stderr, "elbowd: %s\n", message.c_str());
  print_usage(stderr);
  return kExitUsage;
}

bool parse_double(const char* text, double& out) {
  char* end = nullptr;
  errno = 0;
  out = std::strtod(text, &end);
  return errno == 0 && end != text && *end == '\0';
}

bool parse_u64(const char* text, uint64_t& out) {
  char* end = nullptr;
  errno = 0;
  if (*text == '-') return false;
  out = std::strtoull(text, &end, 10);
  return errno == 0 && end != text && *end == '\0';
}

int print_config_errors(const ConfigResult& r) {
  for (const auto& e : r.errors) std::fprintf(stderr, "%s\n", e.to_string().c_str());
  return kExitRuntime;
}

}  // namespace

int main(int argc, char** argv) {
  std::string config_path;
  std::string check_path;
  bool simulate = false;
  double duration_s = 0.0;
  uint64_t seed = 1;
  double speed = 1.0;
  std::string stdout_override;
  bool full_precision = false;
  std::string raw_log_path;
  bool no_raw_log = false;
  std::string udp_override;
  std::string http_override;
  bool no_realtime = false;
  bool quiet = false;
  bool check_mounting = false;
  std::string sim_mag_mount;
  double sim_soft_tissue_deg = 0.0;

  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    // A value that looks like an option is a forgotten value (`--raw-log --udp ...`): refused.
    bool value_was_option = false;
    auto value = [&](const char* name) -> const char* {
      (void)name;
      if (i + 1 >= argc) return nullptr;
      if (std::strncmp(argv[i + 1], "--", 2) == 0) {
        value_was_option = true;
        return nullptr;
      }
      return argv[++i];
    };
    auto option_error = [&](const std::string& message) {
      if (!value_was_option) return usage_error(message);
      std::string m = message;
      m += " (the next argument, '";
      m += argv[i + 1];
      m += "', is an option, not a value)";
      return usage_error(m);
    };
    const char* v = nullptr;
    if (arg == "-h" || arg == "--help") {
      print_usage(stdout);
      return kExitOk;
    } else if (arg == "--config") {
      if (!(v = value("--config"))) return option_error("--config needs a file");
      config_path = v;
    } else if (arg == "--check-config") {
      if (!(v = value("--check-config"))) return option_error("--check-config needs a file");
      check_path = v;
    } else if (arg == "--simulate") {
      simulate = true;
    } else if (arg == "--check-mounting") {
      check_mounting = true;
    } else if (arg == "--sim-mag-mount") {
      if (!(v = value("--sim-mag-mount"))) return option_error("--sim-mag-mount needs signed axes such as y,-x,z");
      sim_mag_mount = v;
    } else if (arg == "--sim-soft-tissue-deg") {
      if (!(v = value("--sim-soft-tissue-deg")) || !parse_double(v, sim_soft_tissue_deg) ||
          !(sim_soft_tissue_deg >= 0.0) || sim_soft_tissue_deg > 10.0)
        return option_error("--sim-soft-tissue-deg needs an angle in degrees in [0, 10]");
    } else if (arg == "--duration") {
      if (!(v = value("--duration")) || !parse_double(v, duration_s) || !(duration_s > 0.0) || duration_s > 1e7)
        return option_error("--duration needs a number of seconds > 0");
    } else if (arg == "--seed") {
      if (!(v = value("--seed")) || !parse_u64(v, seed)) return option_error("--seed needs a non-negative integer");
    } else if (arg == "--speed") {
      if (!(v = value("--speed")) || !parse_double(v, speed) || !(speed > 0.0) || speed > 1000.0)
        return option_error("--speed needs a number in (0, 1000]");
    } else if (arg == "--stdout") {
      if (!(v = value("--stdout"))) return option_error("--stdout needs csv, json or none");
      stdout_override = v;
      if (stdout_override != "csv" && stdout_override != "json" && stdout_override != "none")
        return option_error("--stdout must be csv, json or none, not \"" + stdout_override + "\"");
    } else if (arg == "--full-precision") {
      full_precision = true;
    } else if (arg == "--raw-log") {
      if (!(v = value("--raw-log")) || !*v) return option_error("--raw-log needs a path");
      raw_log_path = v;
    } else if (arg == "--no-raw-log") {
      no_raw_log = true;
    } else if (arg == "--udp") {
      if (!(v = value("--udp"))) return option_error("--udp needs ADDR:PORT");
      udp_override = v;
    } else if (arg == "--http") {
      if (!(v = value("--http"))) return option_error("--http needs PORT or ADDR:PORT");
      http_override = v;
    } else if (arg == "--no-realtime") {
      no_realtime = true;
    } else if (arg == "--quiet" || arg == "-q") {
      quiet = true;
    } else {
      return option_error("unknown option '" + arg + "'");
    }
  }

  if (!check_path.empty()) {
    const ConfigResult r = load_config(check_path);
    if (!r.ok()) return print_config_errors(r);
    std::printf("%s: valid\n", check_path.c_str());
    return kExitOk;
  }
  if (!simulate && (duration_s > 0.0 || speed != 1.0 || seed != 1)) {
    // --duration also makes sense on hardware; --seed and --speed do not.
    if (speed != 1.0 || seed != 1) return usage_error("--seed and --speed need --simulate");
  }
  if (!raw_log_path.empty() && no_raw_log) return usage_error("--raw-log and --no-raw-log exclude each other");
  if (sim_soft_tissue_deg > 0.0 && !simulate) return usage_error("--sim-soft-tissue-deg needs --simulate");
  elbowcal::Mat3 sim_mag_matrix = elbowcal::Mat3::Identity();
  if (!sim_mag_mount.empty()) {
    if (!simulate) return usage_error("--sim-mag-mount needs --simulate");
    std::string why = parse_axes(sim_mag_mount, sim_mag_matrix);
    if (why.empty()) why = check_mount(sim_mag_matrix);
    if (!why.empty()) {
      std::string message = "--sim-mag-mount \"";  // appended, not "x" + string + "y" (GCC 12 -Wrestrict)
      message.append(sim_mag_mount).append("\" ").append(why);
      return usage_error(message);
    }
  }

  Config config;
  const bool have_config_file = !config_path.empty() || !simulate;
  if (have_config_file) {
    if (config_path.empty()) config_path = kDefaultConfigPath;
    const ConfigResult r = load_config(config_path);
    if (!r.ok()) return print_config_errors(r);
    config = r.config;
  }
  if (!stdout_override.empty()) {
    config.stdout_format = stdout_override == "csv" ? StdoutFormat::csv
                           : stdout_override == "json" ? StdoutFormat::json : StdoutFormat::none;
  }
  if (full_precision) config.full_precision = true;
  if (no_realtime) config.realtime_enabled = false;
  if (!udp_override.empty()) {
    const auto colon = udp_override.rfind(':');
    uint64_t port = 0;
    if (colon == std::string::npos || !parse_u64(udp_override.c_str() + colon + 1, port) || port == 0 || port > 65535)
      return usage_error("--udp needs ADDR:PORT, e.g. 127.0.0.1:9870");
    // The address itself, not a TOML snippet built from it (a quote in it gave a TOML syntax error).
    const std::string address = udp_override.substr(0, colon);
    in_addr parsed{};
    if (::inet_pton(AF_INET, address.c_str(), &parsed) != 1) {
      std::string why("--udp: \"");
      why += address;
      why += "\" is not an IPv4 address (ADDR:PORT, e.g. 127.0.0.1:9870)";
      return usage_error(why);
    }
    config.udp_enabled = true;
    config.udp_address = udp_override.substr(0, colon);
    config.udp_port = static_cast<uint16_t>(port);
  }

  if (!http_override.empty()) {
    std::string address;
    uint16_t port = 0;
    bool loopback = false;
    const std::string why = parse_http_address(http_override, address, port, loopback);
    if (!why.empty()) {
      std::string m("--http \"");
      m += http_override;
      m += "\": ";
      m += why;
      return usage_error(m);
    }
    // Serving the angles beyond this machine is a deliberate choice, written down in the config.
    if (!loopback) {
      std::string m("--http \"");
      m += http_override;
      m += "\": only a loopback address (127.x.x.x) on the command line; to serve other machines, set "
           "[output] http = \"ADDR:PORT\" in the config (docs/live-view.md, \"Security\")";
      return usage_error(m);
    }
    config.http_enabled = true;
    config.http_address = address;
    config.http_port = port;
  }

  Board board;
  std::string error;
  bool opened = false;
  if (simulate) {
    SimulationOptions so;
    so.seed = seed;
    so.speed = speed;
    so.mag_chip_mount = sim_mag_matrix;
    so.soft_tissue_deg = sim_soft_tissue_deg;
    // --check-mounting is single-threaded: on the simulated board it runs on a manual clock (time
    // jumps through the waits), as fast as the host computes and without lost samples.
    so.manual_clock = check_mounting;
    opened = open_simulated_board(config, so, board, error);
  } else {
    opened = open_linux_board(config, board, error);
  }
  if (!opened) {
    std::fprintf(stderr, "elbowd: %s\n", error.c_str());
    return kExitRuntime;
  }

  if (check_mounting) return run_mount_check(board, duration_s > 0.0 ? duration_s : 30.0, stdout);

  DaemonOptions options;
  options.config = config;
  options.duration_s = duration_s;
  options.print_summary = !quiet;
  options.http_enabled = config.http_enabled;
  options.http.address = config.http_address;
  options.http.port = config.http_port;
  options.http.max_clients = config.http_max_clients;
  options.http.token = config.http_token;
  options.http.web_dir = config.http_web_dir;
  options.http.full_precision = config.full_precision;
  options.http.board_kind = board.kind;
  OutputOptions& out = options.output;
  out.stdout_format = config.stdout_format;
  out.stdout_stream = stdout;
  out.full_precision = config.full_precision;
  out.udp_enabled = config.udp_enabled;
  out.udp_address = config.udp_address;
  out.udp_port = config.udp_port;
  out.flush_interval_ns = config.raw_log_flush_ms * 1'000'000;
  out.raw_log_mag_upper = config.upper.mag_enabled;
  out.raw_log_mag_fore = config.fore.mag_enabled;
  if (!no_raw_log) {
    if (!raw_log_path.empty()) {
      out.raw_log_path = raw_log_path;
    } else if (have_config_file && config.raw_log_enabled) {
      out.raw_log_path = unique_raw_log_path(config.raw_log_dir);
      out.raw_log_path_automatic = true;
    }
  }
  {
    char started[64];
    const std::time_t now = std::time(nullptr);
    std::tm utc{};
    gmtime_r(&now, &utc);
    std::strftime(started, sizeof started, "%Y-%m-%dT%H:%M:%SZ", &utc);
    out.raw_log_comments.push_back(std::string("elbowd raw log, started ") + started +
                                   ": the paired, resampled samples the tracker consumed; replay with elbow-replay");
    char tick[160];
    std::snprintf(tick, sizeof tick, "tick 100 Hz (t step %.17g s), pairing delay %lld ms, side %s, heading %s",
                  kTickStep_s, static_cast<long long>(config.pairing_delay_ms),
                  config.side == elbowcal::ArmSide::left ? "left" : "right", elbowcal::to_string(config.heading));
    out.raw_log_comments.emplace_back(tick);
    if (simulate) {
      char sim[128];
      std::snprintf(sim, sizeof sim, "simulated board: seed %llu, speed %g", static_cast<unsigned long long>(seed), speed);
      out.raw_log_comments.emplace_back(sim);
    }
  }

  Daemon daemon(board, options);
  return daemon.run();
}
