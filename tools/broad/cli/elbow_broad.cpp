// elbow-broad: our orientation filter on BROAD trials (real IMU data with optical ground truth).
//
//   elbow-broad [options] FOLDER | FILE...
//     --rate native|95      native 285.7 Hz, or a block mean of 3 samples (95.24 Hz). Default native.
//     --json                one JSON object per line per trial and mode, then the means
//     --scalar double|float|fixed   the filter's arithmetic. Default double.
//     --mode both|9d|6d     Default both.
//     --reference mean|last reference sample for a decimated block (default mean: block mean)
//     --set NAME=VALUE      override an OrientationFilterParams field (repeatable), e.g. tau_acc_s=3
//
// BROAD: D. Laidig, M. Caruso, A. Cereatti, T. Seel, "BROAD - A Benchmark for Robust Inertial
// Orientation Estimation", Data 6(7), 2021. CC-BY-4.0.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "elbowcal/broad/metric.hpp"
#include "elbowcal/broad/run.hpp"
#include "elbowcal/broad/trial.hpp"

namespace {

using namespace elbowcal;
using namespace elbowcal::broad;

void usage(std::FILE* out) {
  std::fprintf(out,
               "usage: elbow-broad [--rate native|95] [--json] [--scalar double|float|fixed] [--mode both|9d|6d]\n"
               "                   [--reference mean|last] [--set NAME=VALUE]... FOLDER | FILE...\n");
}

/// Every numeric/boolean parameter by name, for --set.
bool set_param(OrientationFilterParams& p, const std::string& name, double v) {
  struct Entry {
    const char* name;
    double OrientationFilterParams::*field;
  };
  static const Entry entries[] = {
      {"tau_acc_s", &OrientationFilterParams::tau_acc_s},
      {"tau_mag_s", &OrientationFilterParams::tau_mag_s},
      {"bias_sigma_init_rad_s", &OrientationFilterParams::bias_sigma_init_rad_s},
      {"bias_forgetting_time_s", &OrientationFilterParams::bias_forgetting_time_s},
      {"bias_sigma_motion_rad_s", &OrientationFilterParams::bias_sigma_motion_rad_s},
      {"bias_sigma_rest_rad_s", &OrientationFilterParams::bias_sigma_rest_rad_s},
      {"bias_max_rad_s", &OrientationFilterParams::bias_max_rad_s},
      {"rest_filter_tau_s", &OrientationFilterParams::rest_filter_tau_s},
      {"rest_min_s", &OrientationFilterParams::rest_min_s},
      {"rest_gyr_th_rad_s", &OrientationFilterParams::rest_gyr_th_rad_s},
      {"rest_acc_th_m_s2", &OrientationFilterParams::rest_acc_th_m_s2},
      {"mag_current_tau_s", &OrientationFilterParams::mag_current_tau_s},
      {"mag_ref_tau_s", &OrientationFilterParams::mag_ref_tau_s},
      {"mag_norm_th", &OrientationFilterParams::mag_norm_th},
      {"mag_dip_th_deg", &OrientationFilterParams::mag_dip_th_deg},
      {"mag_new_time_s", &OrientationFilterParams::mag_new_time_s},
      {"mag_new_first_time_s", &OrientationFilterParams::mag_new_first_time_s},
      {"mag_new_min_gyr_rad_s", &OrientationFilterParams::mag_new_min_gyr_rad_s},
      {"mag_min_undisturbed_s", &OrientationFilterParams::mag_min_undisturbed_s},
      {"mag_max_rejection_s", &OrientationFilterParams::mag_max_rejection_s},
      {"mag_rejection_factor", &OrientationFilterParams::mag_rejection_factor},
  };
  for (const Entry& e : entries) {
    if (name == e.name) {
      p.*(e.field) = v;
      return true;
    }
  }
  struct Flag {
    const char* name;
    bool OrientationFilterParams::*field;
  };
  static const Flag flags[] = {
      {"motion_bias_estimation", &OrientationFilterParams::motion_bias_estimation},
      {"rest_bias_estimation", &OrientationFilterParams::rest_bias_estimation},
      {"mag_disturbance_rejection", &OrientationFilterParams::mag_disturbance_rejection},
      {"heading_bias_estimation", &OrientationFilterParams::heading_bias_estimation},
  };
  for (const Flag& f : flags) {
    if (name == f.name) {
      p.*(f.field) = v != 0.0;
      return true;
    }
  }
  return false;
}

std::string json_number(double v, bool defined) {
  if (!defined || !std::isfinite(v)) return "null";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.6f", v);
  return buf;
}

std::string json_string(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\u%04x", c);
      out += buf;
    } else {
      out += c;
    }
  }
  return out + "\"";
}

void print_json(const std::string& trial, bool nine_d, const TrialRmse& r) {
  std::printf("{\"trial\": %s, \"mode\": \"%s\", \"total_deg\": %s, \"heading_deg\": %s, \"inclination_deg\": %s}\n",
              json_string(trial).c_str(), nine_d ? "9d" : "6d", json_number(r.total_deg, nine_d).c_str(),
              json_number(r.heading_deg, nine_d).c_str(), json_number(r.inclination_deg, true).c_str());
}

}  // namespace

int main(int argc, char** argv) {
  int factor = 1;
  bool json = false;
  bool run9 = true, run6 = true;
  ScalarKind scalar = ScalarKind::float64;
  BlockReference reference = BlockReference::mean;
  OrientationFilterParams params;
  std::vector<std::string> inputs;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&](const char* opt) -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "elbow-broad: %s needs a value\n", opt);
        std::exit(2);
      }
      return argv[++i];
    };
    if (arg == "--help" || arg == "-h") {
      usage(stdout);
      return 0;
    } else if (arg == "--json") {
      json = true;
    } else if (arg == "--rate") {
      const std::string v = value("--rate");
      if (v == "native") {
        factor = 1;
      } else if (v == "95") {
        factor = 3;
      } else {
        std::fprintf(stderr, "elbow-broad: --rate: expected native or 95, got '%s'\n", v.c_str());
        return 2;
      }
    } else if (arg == "--scalar") {
      const std::string v = value("--scalar");
      if (v == "double") {
        scalar = ScalarKind::float64;
      } else if (v == "float") {
        scalar = ScalarKind::float32;
      } else if (v == "fixed") {
        scalar = ScalarKind::fixed;
      } else {
        std::fprintf(stderr, "elbow-broad: --scalar: expected double, float or fixed, got '%s'\n", v.c_str());
        return 2;
      }
    } else if (arg == "--mode") {
      const std::string v = value("--mode");
      run9 = v == "both" || v == "9d";
      run6 = v == "both" || v == "6d";
      if (!run9 && !run6) {
        std::fprintf(stderr, "elbow-broad: --mode: expected both, 9d or 6d, got '%s'\n", v.c_str());
        return 2;
      }
    } else if (arg == "--reference") {
      const std::string v = value("--reference");
      if (v == "mean") {
        reference = BlockReference::mean;
      } else if (v == "last") {
        reference = BlockReference::last;
      } else {
        std::fprintf(stderr, "elbow-broad: --reference: expected mean or last, got '%s'\n", v.c_str());
        return 2;
      }
    } else if (arg == "--set") {
      const std::string v = value("--set");
      const auto eq = v.find('=');
      char* end = nullptr;
      const double num = eq == std::string::npos ? 0.0 : std::strtod(v.c_str() + eq + 1, &end);
      if (eq == std::string::npos || end == v.c_str() + eq + 1 || *end != '\0' || !std::isfinite(num) ||
          !set_param(params, v.substr(0, eq), num)) {
        std::fprintf(stderr, "elbow-broad: --set: expected NAME=NUMBER with a known parameter, got '%s'\n",
                     v.c_str());
        return 2;
      }
    } else if (!arg.empty() && arg[0] == '-') {
      std::fprintf(stderr, "elbow-broad: unknown option '%s'\n", arg.c_str());
      usage(stderr);
      return 2;
    } else {
      inputs.push_back(arg);
    }
  }
  if (inputs.empty()) {
    usage(stderr);
    return 2;
  }
  std::vector<std::string> files;
  for (const std::string& in : inputs) {
    if (std::filesystem::is_directory(in)) {
      std::string error;
      const auto found = list_trials(in, error);
      if (found.empty()) {
        std::fprintf(stderr, "elbow-broad: %s\n", error.c_str());
        return 1;
      }
      files.insert(files.end(), found.begin(), found.end());
    } else {
      files.push_back(in);
    }
  }

  if (!json) {
    std::printf("# elbow-broad: scalar %s, rate %s, BROAD (Laidig et al., Data 2021, CC-BY-4.0)\n",
                to_string(scalar), factor == 1 ? "native" : "95 (block mean of 3)");
    std::printf("%-46s %9s %9s %9s %9s\n", "trial", "9d_total", "9d_head", "9d_incl", "6d_incl");
  }
  TrialRmse sum9, sum6;
  int count = 0;
  for (const std::string& file : files) {
    Trial trial;
    std::string error;
    if (!read_trial(file, trial, error)) {
      std::fprintf(stderr, "elbow-broad: %s\n", error.c_str());
      return 1;
    }
    if (factor > 1) trial = decimate(trial, factor, reference);
    TrialRmse r9, r6;
    uint64_t saturations = 0;
    if (run9) {
      uint64_t sat = 0;
      r9 = rmse(run_filter(trial, params, true, scalar, &sat), trial);
      saturations += sat;
    }
    if (run6) {
      uint64_t sat = 0;
      r6 = rmse(run_filter(trial, params, false, scalar, &sat), trial);
      saturations += sat;
    }
    if ((run9 && r9.samples == 0) || (run6 && r6.samples == 0)) {
      std::fprintf(stderr, "elbow-broad: %s: no sample has movement and a finite opt_quat\n", file.c_str());
      return 1;
    }
    if (json) {
      if (run9) print_json(trial.name, true, r9);
      if (run6) print_json(trial.name, false, r6);
    } else {
      auto col = [](bool on, double v) {
        char buf[32];
        if (on) {
          std::snprintf(buf, sizeof buf, "%9.3f", v);
        } else {
          std::snprintf(buf, sizeof buf, "%9s", "-");
        }
        return std::string(buf);
      };
      std::printf("%-46s %s %s %s %s\n", trial.name.c_str(), col(run9, r9.total_deg).c_str(),
                  col(run9, r9.heading_deg).c_str(), col(run9, r9.inclination_deg).c_str(),
                  col(run6, r6.inclination_deg).c_str());
    }
    if (scalar == ScalarKind::fixed && saturations > 0) {
      std::fprintf(stderr, "elbow-broad: %s: %llu fixed-point saturation events\n", trial.name.c_str(),
                   static_cast<unsigned long long>(saturations));
    }
    sum9.total_deg += r9.total_deg;
    sum9.heading_deg += r9.heading_deg;
    sum9.inclination_deg += r9.inclination_deg;
    sum6.inclination_deg += r6.inclination_deg;
    ++count;
  }
  const double inv = 1.0 / count;
  TrialRmse mean9{sum9.total_deg * inv, sum9.heading_deg * inv, sum9.inclination_deg * inv, 0};
  TrialRmse mean6{0.0, 0.0, sum6.inclination_deg * inv, 0};
  if (json) {
    if (run9) print_json("mean", true, mean9);
    if (run6) print_json("mean", false, mean6);
  } else {
    auto col = [](bool on, double v) {
      char buf[32];
      if (on) {
        std::snprintf(buf, sizeof buf, "%9.3f", v);
      } else {
        std::snprintf(buf, sizeof buf, "%9s", "-");
      }
      return std::string(buf);
    };
    std::printf("%-46s %s %s %s %s\n", "mean", col(run9, mean9.total_deg).c_str(), col(run9, mean9.heading_deg).c_str(),
                col(run9, mean9.inclination_deg).c_str(), col(run6, mean6.inclination_deg).c_str());
  }
  return 0;
}
