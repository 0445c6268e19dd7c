// elbow-convert as a user runs it: the built binary on Movella DOT exports and generic CSV files,
// its exit codes, messages and files, and the recordings it writes replayed by elbow-replay. The round
// trip: an elbow-sim recording written as a DOT pair (deg/s, µs with a wrapped 32-bit counter, float32
// values as the sensor sends them) and converted back gives the same samples within that precision,
// and elbow-replay the same angles within the tolerance below.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <map>
#include <sstream>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "elbowcal/recording/recording_reader.hpp"
#include "elbowcal/recording/unit_options.hpp"
#include "test_emulator.hpp"
#include "test_dir.hpp"

namespace {

namespace fs = std::filesystem;
using elbowcal::recording::RecordingReader;
using elbowcal::recording::RecordingRow;
using elbowcal::recording::ReadStatus;

const std::string kConvert = ELBOWCAL_BINARY_DIR "/tools/elbow-convert";
const std::string kReplay = ELBOWCAL_BINARY_DIR "/tools/elbow-replay";
const std::string kSim = ELBOWCAL_BINARY_DIR "/tools/elbow-sim";
const std::string kDotDir = ELBOWCAL_SOURCE_DIR "/host_tests/data/dot/";

/// Round trip through the DOT format: largest |angle difference| accepted on rows where both replays
/// give the angle [deg], and the share of rows whose state may differ.
constexpr double kRoundTripAngleTolerance_deg = 0.01;
constexpr double kRoundTripStateMismatchMax = 0.01;
/// Forearm at 50 Hz resampled onto the upper's 100 Hz: RMS of the angle difference to the replay of
/// the original 100 Hz recording, over rows where both give the angle [deg].
constexpr double kResampledAngleRms_deg = 1.0;

std::string read_text(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

std::string q(const fs::path& p) {
  std::string quoted(1, '\'');
  quoted += p.string();
  quoted += '\'';
  return quoted;
}

/// The pieces joined (built piecewise: GCC 12's aarch64 -O3 flags "lit" + std::string with -Wrestrict).
std::string cat(std::initializer_list<std::string_view> pieces) {
  std::string s;
  for (const std::string_view p : pieces) s += p;
  return s;
}

std::string shortest(double v) {
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

/// All data rows of a recording (the reader's own checks apply).
std::vector<RecordingRow> read_recording(const fs::path& p) {
  std::string error;
  auto reader = RecordingReader::open(p.string(), error);
  EXPECT_TRUE(reader) << error;
  std::vector<RecordingRow> rows;
  if (!reader) return rows;
  RecordingRow row;
  ReadStatus s;
  while ((s = reader->next(row)) == ReadStatus::row) rows.push_back(row);
  EXPECT_EQ(s, ReadStatus::end) << reader->error();
  return rows;
}

/// elbow-replay's output CSV: one map per row, by column name (empty cells kept as "").
std::vector<std::map<std::string, std::string>> read_output(const fs::path& p) {
  std::vector<std::map<std::string, std::string>> rows;
  std::ifstream f(p);
  std::string line;
  std::vector<std::string> names;
  auto split = [](const std::string& l) {
    std::vector<std::string> out;
    std::size_t start = 0;
    for (;;) {
      const std::size_t c = l.find(',', start);
      out.push_back(l.substr(start, c == std::string::npos ? std::string::npos : c - start));
      if (c == std::string::npos) break;
      start = c + 1;
    }
    return out;
  };
  while (std::getline(f, line)) {
    if (line.empty() || line[0] == '#') continue;
    if (names.empty()) {
      names = split(line);
      continue;
    }
    const std::vector<std::string> v = split(line);
    std::map<std::string, std::string> m;
    for (std::size_t i = 0; i < names.size() && i < v.size(); ++i) m[names[i]] = v[i];
    rows.push_back(m);
  }
  return rows;
}

struct DotWriteOptions {
  uint64_t start_us = 0;       ///< SampleTimeFine of t = 0
  int every = 1;               ///< write every n-th sample (a lower rate)
  int first = 0;               ///< index of the first sample written
  const char* tag = "1";
};

/// Writes one IMU of `rows` as a Movella DOT SDK export (Rate quantities with mag; docs/convert.md):
/// Acc in m/s^2, Gyr in deg/s, values rounded to float32, SampleTimeFine = start + t in µs mod 2^32.
void write_dot(const fs::path& path, const std::vector<RecordingRow>& rows, int imu, const DotWriteOptions& o) {
  std::ofstream f(path, std::ios::binary);
  const std::string pad(17, ',');
  f << "sep=,\n";
  f << "DeviceTag:," << o.tag << pad << "\n";
  f << "FirmwareVersion:,2.6.0" << pad << "\nAppVersion:,2023.6.0" << pad << "\nSyncStatus:,Synced" << pad << "\n";
  f << "OutputRate:,100Hz" << pad << "\nFilterProfile:,General" << pad << "\n";
  f << "Measurement Mode:,Rate quantities (with mag)" << pad << "\n";
  f << "StartTime:,2023-07-11 20:06:00.086 +0200" << pad << "\nMovella Technologies B. V. 2005-2023,," << pad << "\n\n";
  f << "PacketCounter,SampleTimeFine,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z,Mag_X,Mag_Y,Mag_Z\n";
  uint64_t counter = 1;
  for (std::size_t i = static_cast<std::size_t>(o.first); i < rows.size(); i += static_cast<std::size_t>(o.every)) {
    const elbowcal::ImuSample& s = imu == 0 ? rows[i].sample.upper : rows[i].sample.fore;
    const auto t_us = static_cast<uint64_t>(std::llround(rows[i].sample.t_s * 1e6));
    f << counter++ << ", " << (o.start_us + t_us) % 4294967296ULL;
    auto put = [&](double v) { f << ", " << shortest(static_cast<double>(static_cast<float>(v))); };
    for (int k = 0; k < 3; ++k) put(s.acc_m_s2[k]);
    for (int k = 0; k < 3; ++k) put(s.gyr_rad_s[k] * elbowcal::kDegPerRad);
    for (int k = 0; k < 3; ++k) put(s.mag[k]);
    f << "\n";
  }
}

class ConvertCli : public ::testing::Test {
 protected:
  void SetUp() override {
    for (const std::string& b : {kConvert, kReplay, kSim}) {
      if (!fs::exists(b)) GTEST_SKIP() << b << " not built";
    }
    dir_ = elbowcal::test::make_test_dir("elbowcal_convert_cli_");
  }
  void TearDown() override {
    if (!dir_.empty()) fs::remove_all(dir_);
  }

  struct Result {
    int exit_code = -1;
    std::string out;
    std::string err;
  };

  Result run(const std::string& binary, const std::string& args) {
    const fs::path out = dir_ / "stdout.txt";
    const fs::path err = dir_ / "stderr.txt";
    std::string cmd = elbowcal::test::emulator_prefix();
    cmd += q(binary);
    cmd += " ";
    cmd += args;
    cmd += " </dev/null >";
    cmd += q(out);
    cmd += " 2>";
    cmd += q(err);
    const int status = std::system(cmd.c_str());
    Result r;
    r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    r.out = read_text(out);
    r.err = read_text(err);
    return r;
  }
  Result convert(const std::string& args) { return run(kConvert, args); }

  /// A simulated recording (with truth) of `seconds` at `rate_hz`.
  fs::path simulate(const std::string& name, int seconds, int seed, const std::string& extra = "") {
    const fs::path p = dir_ / name;
    std::string args = "-o ";
    args += q(p);
    args += " --duration ";
    args += std::to_string(seconds);
    args += " --seed ";
    args += std::to_string(seed);
    args += " ";
    args += extra;
    const Result r = run(kSim, args);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return p;
  }

  /// Replays `recording` into `name`; the output rows.
  std::vector<std::map<std::string, std::string>> replay(const fs::path& recording, const std::string& name) {
    const fs::path out = dir_ / name;
    std::string args = q(recording);
    args += " --quiet -o ";
    args += q(out);
    const Result r = run(kReplay, args);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return read_output(out);
  }

  fs::path dir_;
};

TEST_F(ConvertCli, UsageErrorsExitTwo) {
  const std::string up = q(kDotDir + "upper_rate_quantities_mag.csv");
  const std::string fo = q(kDotDir + "fore_rate_quantities_mag.csv");
  const std::string out = q(dir_ / "out.csv");
  const std::string csv_cols = " --time t --gyr1 a,b,c --acc1 a,b,c --gyr2 a,b,c --acc2 a,b,c";
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"", "the first argument must be the input format: dot or csv"},
      {cat({"xls ", up, " -o ", out}), "the first argument must be the input format"},
      {cat({"dot ", up, " ", fo}), "no output: give -o RECORDING.csv"},
      {cat({"dot ", up, " -o ", out}), "dot needs two files"},
      {cat({"dot ", up, " ", fo, " -o ", out, " --gyro-unit deg/s"}), "--gyro-unit is for csv"},
      {cat({"dot ", up, " ", fo, " -o ", out, " --rate fast"}), "--rate must be a number of Hz in [1, 10000], not \"fast\""},
      {cat({"dot ", up, " ", fo, " -o ", out, " --frobnicate"}), "unknown option \"--frobnicate\""},
      {cat({"dot ", up, " ", fo, " -o ", up}), "the output names an input file"},
      {cat({"csv in.csv -o ", out, " --gyr1 a,b,c --acc1 a,b,c --gyr2 a,b,c --acc2 a,b,c"}), "csv needs --time COL"},
      {cat({"csv in.csv -o ", out, " --time t --gyr1 a,b --acc1 a,b,c"}), "--gyr1 needs three column names X,Y,Z, not \"a,b\""},
      {cat({"csv in.csv -o ", out, " --time t --gyr1 a,b,c --acc1 a,b,c"}), "csv needs --gyr2 X,Y,Z and --acc2 X,Y,Z"},
      {cat({"csv in.csv -o ", out, csv_cols, " --gyro-unit furlongs"}), "--gyro-unit must be rad/s or deg/s, not \"furlongs\""},
      {cat({"csv in.csv -o ", out, csv_cols, " --time-unit"}), "--time-unit must be s, ms or us, not \"\""},
      {cat({"csv in.csv -o ", out, csv_cols, " --delimiter ab"}), "--delimiter must be one character or tab"},
      {cat({"csv in.csv -o ", out, csv_cols, " --skip-lines -1"}), "--skip-lines must be a whole number >= 0"},
      {cat({"csv in.csv -o ", out, csv_cols, " --time2 t2"}), "--time2 is for a second input file"},
  };
  for (const auto& [args, message] : bad) {
    const Result r = convert(args);
    EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.err;
    EXPECT_EQ(r.err.rfind(cat({"elbow-convert: ", message}), 0), 0u) << args << "\n" << r.err;
    EXPECT_NE(r.err.find("usage: elbow-convert"), std::string::npos) << args;
    EXPECT_TRUE(r.out.empty()) << args;
  }
  EXPECT_FALSE(fs::exists(dir_ / "out.csv"));
}

TEST_F(ConvertCli, UnitOptionsAreTheReplaysOwn) {
  const Result help = convert("--help");
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_NE(help.out.find(elbowcal::recording::kUnitOptionsUsage), std::string::npos) << help.out;
  const Result replay_help = run(kReplay, "--help");
  EXPECT_NE(replay_help.out.find(elbowcal::recording::kUnitOptionsUsage), std::string::npos) << replay_help.out;
  // The same bad value, the same message from both tools.
  const fs::path in = dir_ / "in.csv";
  std::ofstream(in) << "t,x\n0,1\n";
  const std::string cols = " --time t --gyr1 a,b,c --acc1 a,b,c --gyr2 a,b,c --acc2 a,b,c";
  for (const char* option : {"--gyro-unit", "--acc-unit", "--time-unit"}) {
    std::string c = "csv ";
    c += q(in);
    c += " -o ";
    c += q(dir_ / "o.csv");
    c += cols;
    c += " ";
    c += option;
    c += " parsecs";
    const Result a = convert(c);
    std::string r = q(in);
    r += " ";
    r += option;
    r += " parsecs";
    const Result b = run(kReplay, r);
    EXPECT_EQ(a.exit_code, 2);
    EXPECT_EQ(b.exit_code, 2);
    const std::string first_a = a.err.substr(0, a.err.find('\n'));
    const std::string first_b = b.err.substr(0, b.err.find('\n'));
    EXPECT_EQ(first_a.substr(std::string("elbow-convert: ").size()), first_b.substr(std::string("elbow-replay: ").size()));
  }
}

TEST_F(ConvertCli, DotExportPairConvertsAndReplays) {
  const fs::path out = dir_ / "rec.csv";
  std::string args = "dot ";
  args += q(kDotDir + "upper_rate_quantities_mag.csv");
  args += " ";
  args += q(kDotDir + "fore_rate_quantities_mag.csv");
  args += " -o ";
  args += q(out);
  const Result r = convert(args);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("SampleTimeFine wrapped 1 time (2^32 us)"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("the forearm's linearly interpolated onto them"), std::string::npos) << r.err;
  const std::vector<RecordingRow> rows = read_recording(out);
  // The forearm starts 3 samples later and ends 2 earlier, its clock 40 us behind: the upper's samples
  // 4 .. 237 lie inside the common span.
  ASSERT_EQ(rows.size(), 234u);
  EXPECT_EQ(rows[0].sample.t_s, 0.0);
  EXPECT_TRUE(rows[0].sample.upper.has_mag);
  EXPECT_TRUE(rows[0].sample.fore.has_mag);
  // The upper IMU's values as read (line 17 of the export, its 5th sample), the gyro in rad/s.
  EXPECT_NEAR(rows[0].sample.upper.acc_m_s2.z(), 9.806650161743164, 1e-15);
  EXPECT_NEAR(rows[0].sample.upper.gyr_rad_s.y(), 0.05000000074505806 * elbowcal::kRadPerDeg, 1e-17);
  const Result rep = run(kReplay, q(out) + " -o " + q(dir_ / "out.csv"));
  EXPECT_EQ(rep.exit_code, 0) << rep.err;
  EXPECT_EQ(read_output(dir_ / "out.csv").size(), 234u);
}

TEST_F(ConvertCli, RefusesToOverwriteAndLeavesNoOutputOnBadInput) {
  const fs::path out = dir_ / "rec.csv";
  std::ofstream(out) << "keep me\n";
  std::string args = "dot ";
  args += q(kDotDir + "upper_rate_quantities_mag.csv");
  args += " ";
  args += q(kDotDir + "fore_recording_export.csv");
  args += " -o ";
  args += q(out);
  Result r = convert(args);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find(out.string() + ": already exists"), std::string::npos) << r.err;
  EXPECT_EQ(read_text(out), "keep me\n");
  fs::remove(out);
  // An orientation-only export: an error naming the file and line, and no output.
  std::string bad = "dot ";
  bad += q(kDotDir + "upper_rate_quantities_mag.csv");
  bad += " ";
  bad += q(kDotDir + "extended_euler.csv");
  bad += " -o ";
  bad += q(out);
  r = convert(bad);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find(kDotDir + "extended_euler.csv:12: no Acc_X, Acc_Y, Acc_Z, Gyr_X, Gyr_Y, Gyr_Z columns"),
            std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("Measurement Mode is \"Extended (Euler)\""), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
  // Two exports on clocks 1000 s apart (not synchronized): no common time, an error that says so;
  // --align-start pairs them by their first samples.
  const fs::path late = dir_ / "late.csv";
  {
    std::istringstream in(read_text(kDotDir + "fore_rate_quantities_mag.csv"));
    std::ofstream o(late, std::ios::binary);
    std::string line;
    bool rows = false;
    while (std::getline(in, line)) {
      if (rows) {
        const std::size_t a = line.find(", ") + 2, b = line.find(", ", a);
        const uint64_t t = (std::stoull(line.substr(a, b - a)) + 1000000000ULL) % 4294967296ULL;
        line = line.substr(0, a) + std::to_string(t) + line.substr(b);
      }
      rows = rows || line.rfind("PacketCounter", 0) == 0;
      o << line << "\n";
    }
  }
  std::string apart = "dot ";
  apart += q(kDotDir + "upper_rate_quantities_mag.csv");
  apart += " ";
  apart += q(late);
  apart += " -o ";
  apart += q(out);
  r = convert(apart);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("elbow-convert: no common time: "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("--align-start makes both start together"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
  r = convert(apart + " --align-start");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(read_recording(out).size(), 235u);
}

TEST_F(ConvertCli, SimulatorRoundTripThroughDotGivesTheSameSamplesAndAngles) {
  const fs::path sim = simulate("sim.csv", 40, 5);
  const std::vector<RecordingRow> original = read_recording(sim);
  ASSERT_EQ(original.size(), 4000u);
  // The counter starts 12.5 s before its wrap: it wraps mid-recording.
  DotWriteOptions o;
  o.start_us = 4294967296ULL - 12500000ULL;
  write_dot(dir_ / "upper.csv", original, 0, o);
  o.tag = "2";
  write_dot(dir_ / "fore.csv", original, 1, o);
  const fs::path rec = dir_ / "rec.csv";
  std::string args = "dot ";
  args += q(dir_ / "upper.csv");
  args += " ";
  args += q(dir_ / "fore.csv");
  args += " -o ";
  args += q(rec);
  const Result r = convert(args);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("no resampling"), std::string::npos) << r.err;
  const std::vector<RecordingRow> back = read_recording(rec);
  ASSERT_EQ(back.size(), original.size());
  // The same samples within the format's precision: whole µs, float32 values (relative 2^-24).
  const double rel = 1.2e-7;
  for (std::size_t i = 0; i < back.size(); ++i) {
    const elbowcal::PairedSample& a = original[i].sample;
    const elbowcal::PairedSample& b = back[i].sample;
    ASSERT_NEAR(b.t_s, a.t_s, 1e-9) << i;
    for (int k = 0; k < 3; ++k) {
      ASSERT_NEAR(b.upper.gyr_rad_s[k], a.upper.gyr_rad_s[k], rel * std::fabs(a.upper.gyr_rad_s[k]) + 1e-15) << i;
      ASSERT_NEAR(b.fore.gyr_rad_s[k], a.fore.gyr_rad_s[k], rel * std::fabs(a.fore.gyr_rad_s[k]) + 1e-15) << i;
      ASSERT_NEAR(b.upper.acc_m_s2[k], a.upper.acc_m_s2[k], rel * std::fabs(a.upper.acc_m_s2[k])) << i;
      ASSERT_NEAR(b.fore.acc_m_s2[k], a.fore.acc_m_s2[k], rel * std::fabs(a.fore.acc_m_s2[k])) << i;
      ASSERT_NEAR(b.upper.mag[k], a.upper.mag[k], rel * std::fabs(a.upper.mag[k])) << i;
    }
  }
  // elbow-replay gives the same angles within the tolerance, and (almost everywhere) the same state.
  const auto ref = replay(sim, "ref_out.csv");
  const auto got = replay(rec, "rt_out.csv");
  ASSERT_EQ(ref.size(), got.size());
  double worst = 0.0;
  std::size_t compared = 0, state_mismatch = 0;
  for (std::size_t i = 0; i < ref.size(); ++i) {
    if (ref[i].at("state") != got[i].at("state")) ++state_mismatch;
    for (const char* angle : {"flexion_deg", "pronation_deg"}) {
      const std::string& x = ref[i].at(angle);
      const std::string& y = got[i].at(angle);
      if (x.empty() || y.empty()) continue;
      worst = std::max(worst, std::fabs(std::stod(x) - std::stod(y)));
      ++compared;
    }
  }
  std::printf("round trip: %zu angles compared, max |difference| %.6f deg, %zu of %zu rows in another state\n",
              compared, worst, state_mismatch, ref.size());
  EXPECT_GT(compared, 2u * 3000u);  // both angles on most rows: the comparison has substance
  EXPECT_LE(worst, kRoundTripAngleTolerance_deg);
  EXPECT_LE(static_cast<double>(state_mismatch), kRoundTripStateMismatchMax * static_cast<double>(ref.size()));
}

TEST_F(ConvertCli, MismatchedRatesAreResampledWithAWarning) {
  // The forearm at half the rate (50 Hz) and starting 1 s later: resampled onto the upper's 100 Hz.
  const fs::path sim = simulate("sim.csv", 40, 6);
  const std::vector<RecordingRow> original = read_recording(sim);
  DotWriteOptions o;
  o.start_us = 1000000;
  write_dot(dir_ / "upper.csv", original, 0, o);
  o.every = 2;
  o.first = 101;  // odd indices from 1.01 s on
  write_dot(dir_ / "fore.csv", original, 1, o);
  const fs::path rec = dir_ / "rec.csv";
  std::string args = "dot ";
  args += q(dir_ / "upper.csv");
  args += " ";
  args += q(dir_ / "fore.csv");
  args += " -o ";
  args += q(rec);
  const Result r = convert(args);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("elbow-convert: warning: the sample rates differ: "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("50.000 Hz; the forearm resampled onto the upper IMU's sample times by linear interpolation"),
            std::string::npos)
      << r.err;
  const std::vector<RecordingRow> back = read_recording(rec);
  // The upper's samples 101 .. 3999 (the common span), t from 0.
  ASSERT_EQ(back.size(), 3899u);
  EXPECT_EQ(back[0].sample.t_s, 0.0);
  for (std::size_t j = 0; j < back.size(); ++j) {
    const std::size_t i = j + 101;
    ASSERT_EQ(back[j].sample.upper.acc_m_s2.x(), static_cast<double>(static_cast<float>(original[i].sample.upper.acc_m_s2.x())));
    // On odd original indices the forearm sample itself; between two on the even ones.
    if (i % 2) {
      ASSERT_EQ(back[j].sample.fore.acc_m_s2.y(), static_cast<double>(static_cast<float>(original[i].sample.fore.acc_m_s2.y())));
    }
  }
  // The angles of the 50 Hz forearm follow the original's once both track (docs/convert.md gives the figure).
  const auto ref = replay(sim, "ref_out.csv");
  const auto got = replay(rec, "rs_out.csv");
  ASSERT_EQ(got.size(), back.size());
  double sum2 = 0.0, worst = 0.0;
  std::size_t n = 0;
  for (std::size_t j = 0; j < got.size(); ++j) {
    for (const char* angle : {"flexion_deg", "pronation_deg"}) {
      const std::string& x = ref[j + 101].at(angle);
      const std::string& y = got[j].at(angle);
      if (x.empty() || y.empty()) continue;
      const double d = std::stod(x) - std::stod(y);
      sum2 += d * d;
      worst = std::max(worst, std::fabs(d));
      ++n;
    }
  }
  const double rms = n ? std::sqrt(sum2 / static_cast<double>(n)) : 0.0;
  std::printf("forearm at 50 Hz resampled to 100 Hz: %zu angles compared, RMS difference %.4f deg, max %.4f deg\n", n,
              rms, worst);
  EXPECT_GT(n, 2u * 2500u);
  EXPECT_LE(rms, kResampledAngleRms_deg);
}

TEST_F(ConvertCli, GenericOneFilePassThroughIsBitIdentical) {
  const fs::path sim = simulate("sim.csv", 20, 7);
  const fs::path rec = dir_ / "rec.csv";
  std::string args = "csv ";
  args += q(sim);
  args += " -o ";
  args += q(rec);
  args += " --time t --gyr1 gyr1_x,gyr1_y,gyr1_z --acc1 acc1_x,acc1_y,acc1_z --mag1 mag1_x,mag1_y,mag1_z";
  args += " --gyr2 gyr2_x,gyr2_y,gyr2_z --acc2 acc2_x,acc2_y,acc2_z --mag2 mag2_x,mag2_y,mag2_z";
  const Result r = convert(args);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::vector<RecordingRow> a = read_recording(sim);
  const std::vector<RecordingRow> b = read_recording(rec);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a[i].sample.t_s, b[i].sample.t_s) << i;
    ASSERT_EQ(a[i].sample.upper.gyr_rad_s, b[i].sample.upper.gyr_rad_s) << i;
    ASSERT_EQ(a[i].sample.fore.acc_m_s2, b[i].sample.fore.acc_m_s2) << i;
    ASSERT_EQ(a[i].sample.fore.mag, b[i].sample.fore.mag) << i;
  }
  // The tracker sees the same samples: the same output, to the last digit (truth columns aside).
  const auto ref = replay(sim, "ref_out.csv");
  const auto got = replay(rec, "got_out.csv");
  ASSERT_EQ(ref.size(), got.size());
  for (std::size_t i = 0; i < ref.size(); ++i) {
    ASSERT_EQ(ref[i].at("flexion_deg"), got[i].at("flexion_deg")) << i;
    ASSERT_EQ(ref[i].at("pronation_deg"), got[i].at("pronation_deg")) << i;
  }
}

TEST_F(ConvertCli, GenericTwoFilesWithUnits) {
  // IMU1 in one file (t in ms, deg/s, g; ';' between fields), IMU2 in another (t in ms too).
  const fs::path sim = simulate("sim.csv", 10, 8, "--no-mag");
  const std::vector<RecordingRow> a = read_recording(sim);
  {
    std::ofstream u(dir_ / "u.csv"), f(dir_ / "f.csv");
    u << "# logger export\nms;wx;wy;wz;ax;ay;az\n";
    f << "ms;wx;wy;wz;ax;ay;az\n";
    for (const RecordingRow& row : a) {
      const std::string ms = shortest(std::round(row.sample.t_s * 1e6) / 1e3);
      for (int imu = 0; imu < 2; ++imu) {
        std::ofstream& o = imu ? f : u;
        const elbowcal::ImuSample& s = imu ? row.sample.fore : row.sample.upper;
        o << ms;
        for (int k = 0; k < 3; ++k) o << ';' << shortest(s.gyr_rad_s[k] * elbowcal::kDegPerRad);
        for (int k = 0; k < 3; ++k) o << ';' << shortest(s.acc_m_s2[k] / 9.80665);
        o << '\n';
      }
    }
  }
  const fs::path rec = dir_ / "rec.csv";
  std::string args = "csv ";
  args += q(dir_ / "u.csv");
  args += " ";
  args += q(dir_ / "f.csv");
  args += " -o ";
  args += q(rec);
  args += " --delimiter ';' --time ms --time-unit ms --gyro-unit deg/s --acc-unit g";
  args += " --gyr1 wx,wy,wz --acc1 ax,ay,az --gyr2 wx,wy,wz --acc2 ax,ay,az";
  const Result r = convert(args);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::vector<RecordingRow> b = read_recording(rec);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    ASSERT_NEAR(a[i].sample.t_s, b[i].sample.t_s, 1e-12) << i;
    for (int k = 0; k < 3; ++k) {
      ASSERT_NEAR(a[i].sample.upper.gyr_rad_s[k], b[i].sample.upper.gyr_rad_s[k], 1e-14) << i;
      ASSERT_NEAR(a[i].sample.fore.acc_m_s2[k], b[i].sample.fore.acc_m_s2[k], 1e-13) << i;
    }
    ASSERT_FALSE(b[i].sample.upper.has_mag);
  }
}

TEST_F(ConvertCli, SignalWhileReadingLeavesNoOutput) {
  if (elbowcal::test::under_emulator()) GTEST_SKIP() << "signal test runs on host builds only";
  for (const int sig : {SIGINT, SIGTERM}) {
    const fs::path fifo = dir_ / "upper.fifo";
    const fs::path out = dir_ / "rec.csv";
    fs::remove(fifo);
    ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
    const pid_t pid = ::fork();
    if (pid == 0) {
      const std::string fore = kDotDir + "fore_rate_quantities_mag.csv";
      ::execl(kConvert.c_str(), kConvert.c_str(), "dot", fifo.c_str(), fore.c_str(), "-o", out.c_str(),
              static_cast<char*>(nullptr));
      ::_exit(127);
    }
    int fd = -1;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    while ((fd = ::open(fifo.c_str(), O_WRONLY | O_NONBLOCK)) < 0 && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    ASSERT_GE(fd, 0) << "elbow-convert never opened its input";
    const std::string head = read_text(kDotDir + "upper_rate_quantities_mag.csv").substr(0, 2000);
    EXPECT_EQ(::write(fd, head.data(), head.size()), static_cast<ssize_t>(head.size()));
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    ::kill(pid, sig);
    int status = 0;
    ::waitpid(pid, &status, 0);
    ::close(fd);
    EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == sig) << "status " << status;
    EXPECT_FALSE(fs::exists(out));
  }
}

}  // namespace
