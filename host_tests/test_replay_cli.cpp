// elbow-replay as a user runs it: the built binary, its exit codes, messages and files. Independent
// of the tracker's accuracy.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "test_dir.hpp"
#include "test_emulator.hpp"
#include "test_portable_inputs.hpp"

namespace {

namespace fs = std::filesystem;

const std::string kBinary = ELBOWCAL_BINARY_DIR "/tools/elbow-replay";
const std::string kHeader =
    "t,gyr1_x,gyr1_y,gyr1_z,acc1_x,acc1_y,acc1_z,gyr2_x,gyr2_y,gyr2_z,acc2_x,acc2_y,acc2_z";

std::string shortest(double v) {
  char buf[64];
  const auto res = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, res.ptr);
}

std::string read_file(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

void write_file(const fs::path& p, const std::string& text) {
  std::ofstream f(p, std::ios::binary);
  f << text;
}

std::vector<std::string> split_lines(const std::string& text) {
  std::vector<std::string> lines;
  std::size_t start = 0;
  while (start < text.size()) {
    std::size_t end = text.find('\n', start);
    if (end == std::string::npos) end = text.size();
    lines.push_back(text.substr(start, end - start));
    start = end + 1;
  }
  return lines;
}

std::vector<std::string> split_fields(const std::string& line) {
  std::vector<std::string> f;
  std::size_t start = 0;
  for (;;) {
    const std::size_t c = line.find(',', start);
    f.push_back(line.substr(start, c == std::string::npos ? std::string::npos : c - start));
    if (c == std::string::npos) break;
    start = c + 1;
  }
  return f;
}

/// True when the text holds "nan" or "inf" in any case, other than in the summary's own label for
/// the skipped-row count.
bool mentions_non_finite(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  for (const std::string label : {"skipped_nan_rows", "skipped nan rows"}) {
    for (std::size_t at = s.find(label); at != std::string::npos; at = s.find(label)) s.erase(at, label.size());
  }
  return s.find("nan") != std::string::npos || s.find("inf") != std::string::npos;
}

struct Recording {
  bool truth = false;
  bool mag = false;
  std::vector<int> nan_rows;  ///< 0-based data rows with a NaN gyro sample
};

/// A plausible recording: rest, then motion about two axes. Values from `seed`.
std::string make_recording(int rows, unsigned seed, const Recording& opt = {}) {
  std::mt19937 rng(seed);
  elbowcal::test::Normal noise(0.0, 0.002);
  std::string s = "# synthetic, seed " + std::to_string(seed) + "\n" + kHeader;
  if (opt.mag) s += ",mag1_x,mag1_y,mag1_z,mag2_x,mag2_y,mag2_z";
  if (opt.truth) {
    s += ",flexion_true_deg,pronation_true_deg,flexion_axis_true_x,flexion_axis_true_y,flexion_axis_true_z,"
         "pronation_axis_true_x,pronation_axis_true_y,pronation_axis_true_z";
  }
  s += "\n";
  for (int i = 0; i < rows; ++i) {
    const double t = 10.0 + i / 100.0;
    const double moving = i > 200 ? 1.0 : 0.0;
    const double w = 2.0 * 3.14159265358979 * 1.0;
    std::vector<double> v = {
        moving * 0.8 * elbowcal::test::portable_cos(w * t) + noise(rng), noise(rng), noise(rng),
        noise(rng), noise(rng), 9.81 + noise(rng),
        moving * 0.8 * elbowcal::test::portable_cos(w * t) + noise(rng), moving * 1.2 * elbowcal::test::portable_sin(w * t) + noise(rng), noise(rng),
        noise(rng), noise(rng), 9.81 + noise(rng)};
    s += shortest(t);
    for (std::size_t k = 0; k < v.size(); ++k) {
      const bool nan = k == 1 && std::find(opt.nan_rows.begin(), opt.nan_rows.end(), i) != opt.nan_rows.end();
      s += ',';
      s += nan ? std::string("nan") : shortest(v[k]);
    }
    if (opt.mag) s += ",20,0,-40,20.5,0.1,-39";
    if (opt.truth) {
      s += ',';
      s += shortest(moving * 40.0 * elbowcal::test::portable_sin(w * t));
      s += ',';
      s += shortest(moving * 60.0 * elbowcal::test::portable_cos(w * t));
      s += ",1,0,0,0,1,0";
    }
    s += "\n";
  }
  return s;
}

class ReplayCli : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(kBinary)) GTEST_SKIP() << "elbow-replay not built at " << kBinary;
    dir_ = elbowcal::test::make_test_dir("elbowcal_replay_");
  }
  void TearDown() override {
    if (!dir_.empty()) fs::remove_all(dir_);
  }

  struct Result {
    int exit_code = -1;
    std::string out;
    std::string err;
  };

  // Appended piecewise: GCC 12's aarch64 -O3 flags `"'" + std::string + "'"` with a false -Wrestrict.
  static std::string q(const fs::path& p) {
    std::string quoted(1, '\'');
    quoted += p.string();
    quoted += '\'';
    return quoted;
  }

  Result run(const std::string& args, const std::string& stdin_redirect = "</dev/null") {
    const fs::path out = dir_ / "stdout.txt";
    const fs::path err = dir_ / "stderr.txt";
    const std::string cmd = elbowcal::test::emulator_prefix() + q(kBinary) + " " + args + " " + stdin_redirect + " >" + q(out) + " 2>" + q(err);
    const int status = std::system(cmd.c_str());
    Result r;
    r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    r.out = read_file(out);
    r.err = read_file(err);
    return r;
  }

  fs::path file(const std::string& name, const std::string& text) {
    const fs::path p = dir_ / name;
    write_file(p, text);
    return p;
  }

  fs::path dir_;
};

TEST_F(ReplayCli, UsageErrorsExitTwo) {
  const fs::path in = file("in.csv", make_recording(50, 1));
  const std::vector<std::string> bad = {
      "",
      q(in) + " --side up",
      q(in) + " --side",
      q(in) + " --heading 7d",
      q(in) + " --heading",
      q(in) + " -o",
      q(in) + " --frobnicate",
      q(in) + " " + q(in),
      q(in) + " --summary-json",
      q(in) + " --zero-at",
      q(in) + " --zero-at soon",
      q(in) + " --zero-at 1.5s",
      q(in) + " --zero-at inf",
      q(in) + " -o " + q(dir_ / "same") + " --summary-json " + q(dir_ / "same"),
  };
  for (const std::string& args : bad) {
    const Result r = run(args);
    EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.err;
    EXPECT_NE(r.err.find("usage: elbow-replay"), std::string::npos) << args;
    EXPECT_TRUE(r.out.empty()) << args;
  }
  EXPECT_FALSE(fs::exists(dir_ / "same"));
}

TEST_F(ReplayCli, HelpExitsZero) {
  const Result r = run("--help");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("--heading 6d|9d|auto"), std::string::npos);
}

TEST_F(ReplayCli, MissingInputExitsOne) {
  const Result r = run(q(dir_ / "absent.csv"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find((dir_ / "absent.csv").string() + ": cannot open: "), std::string::npos) << r.err;
}

TEST_F(ReplayCli, BadInputGivesFileLineColumnAndRemovesPartialOutput) {
  // Past the read-ahead (101 rows), so some output was already written when the error comes.
  std::string text = make_recording(300, 2);
  std::vector<std::string> lines = split_lines(text);
  std::vector<std::string> f = split_fields(lines[250]);
  f[2] = "abc";
  std::string bad_line;
  for (std::size_t i = 0; i < f.size(); ++i) bad_line += (i ? "," : "") + f[i];
  lines[250] = bad_line;
  std::string joined;
  for (const auto& l : lines) joined += l + "\n";
  const fs::path in = file("bad.csv", joined);
  const fs::path out = dir_ / "out.csv";
  const Result r = run(q(in) + " -o " + q(out) + " --summary-json " + q(dir_ / "s.json"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.err, "elbow-replay: " + in.string() + ":251:3 (gyr1_y): not a number: \"abc\"\n");
  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(fs::exists(dir_ / "s.json"));

  const std::vector<std::pair<std::string, std::string>> cases = {
      {"", ":1: empty file"},
      {"t,gyr1_x\n0,1\n", ":1: missing required columns gyr1_y, gyr1_z, acc1_x"},
      {kHeader + "\n0,1,2,3,4,5,6,7,8,9,10,11,12\n0,1,2,3,4,5,6,7,8,9,10,11,12\n",
       ":3:1 (t): time not strictly increasing: \"0\" after \"0\" (line 2)"},
      // With its line end (without one, a cut last line is a warning: ReplayChecks.TruncatedLastLine...).
      {kHeader + "\n0,1,2,3,4,5,6,7,8,9,10,11,12\n0.01,1,2,3,4,5,6,7,8,9,10\n",
       ":3:12 (acc2_y): truncated line: expected 13 fields, got 11"},
      {kHeader + "\n", ":1: no data rows after the header"},
  };
  for (const auto& [content, message] : cases) {
    const fs::path p = file("case.csv", content);
    const Result c = run(q(p));
    EXPECT_EQ(c.exit_code, 1) << message;
    EXPECT_NE(c.err.find("elbow-replay: " + p.string() + message), std::string::npos) << c.err;
    EXPECT_EQ(std::count(c.err.begin(), c.err.end(), '\n'), 1) << c.err;
  }
}

TEST_F(ReplayCli, RefusesToOverwrite) {
  const fs::path in = file("in.csv", make_recording(150, 3));
  const fs::path out = file("out.csv", "keep me\n");
  Result r = run(q(in) + " -o " + q(out));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find(out.string() + ": exists"), std::string::npos) << r.err;
  EXPECT_EQ(read_file(out), "keep me\n");
  EXPECT_TRUE(r.out.empty());

  const fs::path summary = file("summary.json", "{}\n");
  r = run(q(in) + " -o " + q(dir_ / "new.csv") + " --summary-json " + q(summary));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(read_file(summary), "{}\n");
  EXPECT_FALSE(fs::exists(dir_ / "new.csv"));  // nothing half-done left behind

  // The input itself is protected the same way.
  r = run(q(in) + " -o " + q(in));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(read_file(in), make_recording(150, 3));
}

TEST_F(ReplayCli, WriteFailureExitsOne) {
  if (!fs::exists("/dev/full")) GTEST_SKIP() << "/dev/full not available";
  const fs::path in = file("in.csv", make_recording(3000, 13));
  const fs::path err = dir_ / "err.txt";
  const std::string cmd = elbowcal::test::emulator_prefix() + q(kBinary) + " " + q(in) + " >/dev/full 2>" + q(err);
  const int status = std::system(cmd.c_str());
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 1);
  EXPECT_NE(read_file(err).find("elbow-replay: <stdout>: write error"), std::string::npos) << read_file(err);
}

TEST_F(ReplayCli, OneRowPerInputRowWithTheSameTime) {
  for (const unsigned seed : {4u, 5u, 6u}) {
    const int rows = 400 + static_cast<int>(seed) * 37;
    const std::string text = make_recording(rows, seed);
    const fs::path in = file("in" + std::to_string(seed) + ".csv", text);
    const fs::path out = dir_ / ("out" + std::to_string(seed) + ".csv");
    const Result r = run(q(in) + " -o " + q(out));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_TRUE(r.out.empty());
    const std::vector<std::string> in_lines = split_lines(text);
    const std::vector<std::string> out_lines = split_lines(read_file(out));
    ASSERT_EQ(out_lines.size(), static_cast<std::size_t>(rows) + 1);
    EXPECT_EQ(out_lines[0],
              "t,flexion_deg,pronation_deg,carrying_deg,axis1_x,axis1_y,axis1_z,axis2_x,axis2_y,axis2_z,"
              "state,quality,hold,heading_offset_deg,heading_rating,heading_source");
    for (int i = 0; i < rows; ++i) {
      const std::vector<std::string> of = split_fields(out_lines[i + 1]);
      ASSERT_EQ(of.size(), 16u) << out_lines[i + 1];
      EXPECT_TRUE(of[15] == "magnetometer" || of[15] == "constraint") << of[15];
      EXPECT_EQ(of[0], split_fields(in_lines[i + 2])[0]) << "row " << i;
      EXPECT_TRUE(of[10] == "zeroing" || of[10] == "calibrating" || of[10] == "tracking") << of[10];
    }
    EXPECT_NE(r.err.find("samples:          " + std::to_string(rows) + " rows"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("sample rate:      100.000 Hz"), std::string::npos) << r.err;
  }
}

TEST_F(ReplayCli, NanRowsAreSkippedButKeepTheirOutputRow) {
  Recording opt;
  opt.nan_rows = {50, 120, 121};
  const std::string text = make_recording(300, 7, opt);
  const fs::path in = file("in.csv", text);
  const Result r = run(q(in) + " --summary-json " + q(dir_ / "s.json"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::vector<std::string> out = split_lines(r.out);
  ASSERT_EQ(out.size(), 301u);
  for (const int i : opt.nan_rows) {
    const std::vector<std::string> f = split_fields(out[static_cast<std::size_t>(i) + 1]);
    EXPECT_EQ(f[0], shortest(10.0 + i / 100.0));
    EXPECT_EQ(f[1], "");
    EXPECT_EQ(f[2], "");
    EXPECT_EQ(f[12], "bad_sample");
  }
  // Data row 50 is on line 53 (a comment line and the header come first).
  EXPECT_NE(r.err.find("skipped NaN rows: 3 (first at line 53)"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("300 rows, 297 ticks"), std::string::npos) << r.err;
  const std::string json = read_file(dir_ / "s.json");
  EXPECT_NE(json.find("\"skipped_nan_rows\":3,\"first_skipped_line\":53"), std::string::npos) << json;
  EXPECT_NE(json.find("\"samples\":300,\"ticks\":297"), std::string::npos) << json;
}

TEST_F(ReplayCli, StdinGivesTheSameBytesAsAFile) {
  const fs::path in = file("in.csv", make_recording(500, 8));
  const Result from_file = run(q(in));
  const Result from_stdin = run("-", "<" + q(in));
  ASSERT_EQ(from_file.exit_code, 0) << from_file.err;
  ASSERT_EQ(from_stdin.exit_code, 0) << from_stdin.err;
  EXPECT_EQ(from_file.out, from_stdin.out);
  EXPECT_NE(from_stdin.err.find("<stdin>"), std::string::npos);
}

TEST_F(ReplayCli, IdenticalInputsGiveIdenticalBytes) {
  const fs::path in = file("in.csv", make_recording(800, 9, {true, true, {}}));
  const Result a = run(q(in) + " -o " + q(dir_ / "a.csv") + " --summary-json " + q(dir_ / "a.json"));
  const Result b = run(q(in) + " -o " + q(dir_ / "b.csv") + " --summary-json " + q(dir_ / "b.json"));
  ASSERT_EQ(a.exit_code, 0) << a.err;
  ASSERT_EQ(b.exit_code, 0) << b.err;
  EXPECT_EQ(read_file(dir_ / "a.csv"), read_file(dir_ / "b.csv"));
  EXPECT_FALSE(read_file(dir_ / "a.csv").empty());
  std::string ja = read_file(dir_ / "a.json");
  std::string jb = read_file(dir_ / "b.json");
  EXPECT_EQ(ja, jb);
}

TEST_F(ReplayCli, JsonLines) {
  const fs::path in = file("in.csv", make_recording(250, 10));
  const Result r = run(q(in) + " --json --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(r.err.empty()) << r.err;
  const std::vector<std::string> lines = split_lines(r.out);
  ASSERT_EQ(lines.size(), 250u);
  for (const std::string& l : lines) {
    ASSERT_FALSE(l.empty());
    EXPECT_EQ(l.front(), '{');
    EXPECT_EQ(l.back(), '}');
    EXPECT_EQ(l.rfind("{\"t\":", 0), 0u);
    EXPECT_NE(l.find("\"heading_rating\":"), std::string::npos);
  }
}

TEST_F(ReplayCli, SummaryJsonHasTruthSectionsOnlyWithTruth) {
  const fs::path plain = file("plain.csv", make_recording(300, 11));
  const fs::path truth = file("truth.csv", make_recording(300, 11, {true, false, {}}));
  Result r = run(q(plain) + " --quiet --summary-json " + q(dir_ / "p.json"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string pj = read_file(dir_ / "p.json");
  EXPECT_EQ(pj.front(), '{');
  EXPECT_EQ(pj.substr(pj.size() - 2), "}\n");
  EXPECT_NE(pj.find("\"truth_axes\":null"), std::string::npos) << pj;
  EXPECT_NE(pj.find("\"truth_angles\":null"), std::string::npos) << pj;
  const std::size_t rate_at = pj.find("\"sample_rate_hz\":");
  ASSERT_NE(rate_at, std::string::npos) << pj;
  const std::size_t rate_begin = rate_at + std::string("\"sample_rate_hz\":").size();
  double rate = 0.0;
  std::from_chars(pj.data() + rate_begin, pj.data() + pj.size(), rate);
  EXPECT_NEAR(rate, 100.0, 1e-9) << pj;
  for (const char* key : {"\"zero_pose_taken\":", "\"motion_onset_t_s\":", "\"converged_t_s\":",
                          "\"flexion_axis\":", "\"pronation_axis\":", "\"heading\":"}) {
    EXPECT_NE(pj.find(key), std::string::npos) << key << " in " << pj;
  }

  r = run(q(truth) + " --summary-json " + q(dir_ / "t.json"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string tj = read_file(dir_ / "t.json");
  EXPECT_NE(tj.find("\"truth_axes\":{\"flexion_axis_error_deg\":"), std::string::npos) << tj;
  EXPECT_NE(tj.find("\"truth_angles\":{\"tracking\":{\"rows\":"), std::string::npos) << tj;
  EXPECT_NE(r.err.find("axes within 2 deg: "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("angles, tracking rows: "), std::string::npos) << r.err;
  EXPECT_FALSE(mentions_non_finite(tj)) << tj;
}

// The synthetic recording starts at t = 10 s, still for 2 s, then moves: the automatic zero comes
// after 0.5 s;
// --zero-at moves it to the given time, in motion as well; past the end the summary says so.
TEST_F(ReplayCli, ZeroAtTakesTheZeroPoseAtTheGivenTime) {
  const fs::path in = file("in.csv", make_recording(600, 5));
  Result r = run(q(in) + " -o " + q(dir_ / "auto.csv"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("zero pose:        t = 10.490 s\n"), std::string::npos) << r.err;
  r = run(q(in) + " -o " + q(dir_ / "still.csv") + " --zero-at 11.25");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("zero pose:        t = 11.250 s (--zero-at 11.250 s)"), std::string::npos) << r.err;
  r = run(q(in) + " -o " + q(dir_ / "moving.csv") + " --zero-at 14");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("zero pose:        t = 14.000 s"), std::string::npos) << r.err;
  const std::string moving = read_file(dir_ / "moving.csv");
  EXPECT_NE(moving.find("\n13.99,,,,"), std::string::npos) << "no zero, so no angles, before 14 s";
  r = run(q(in) + " -o " + q(dir_ / "late.csv") + " --zero-at 70");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("not taken: --zero-at 70.000 s is past the recording's end"), std::string::npos) << r.err;
}

TEST_F(ReplayCli, SoftTissueLowPassIsReportedAndCanBeSwitchedOff) {
  // elbow-sim's wobbling mounts (0.5 deg at 10 Hz): the low-pass engages and the summary says so; with
  // --window-low-pass 0 it never does, and the fit does not converge.
  const std::string sim = ELBOWCAL_BINARY_DIR "/tools/elbow-sim";
  if (!fs::exists(sim)) GTEST_SKIP() << "elbow-sim not built";
  const fs::path rec = dir_ / "wobble.csv";
  const std::string make = elbowcal::test::emulator_prefix() + q(sim) + " -o " + q(rec) +
                           " --seed 2 --duration 25 --no-mag --soft-tissue-deg 0.5 >/dev/null 2>&1";
  ASSERT_EQ(std::system(make.c_str()), 0);
  Result r = run(q(rec) + " -o " + q(dir_ / "on.csv") + " --summary-json " + q(dir_ / "on.json"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("soft tissue:      the sensors wobble on their segments ("), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("Hz): the axis window low-passed from t = "), std::string::npos) << r.err;
  const std::string on = read_file(dir_ / "on.json");
  EXPECT_NE(on.find("\"window_low_pass_engaged\":true"), std::string::npos) << on;
  EXPECT_NE(on.find("\"converged\":true"), std::string::npos) << on;
  r = run(q(rec) + " -o " + q(dir_ / "off.csv") + " --summary-json " + q(dir_ / "off.json") + " --window-low-pass 0");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.err.find("soft tissue:"), std::string::npos) << r.err;
  const std::string off = read_file(dir_ / "off.json");
  EXPECT_NE(off.find("\"window_low_pass_engaged\":false"), std::string::npos) << off;
  EXPECT_NE(off.find("\"converged\":false"), std::string::npos) << off;
  for (const char* bad : {" --window-low-pass", " --window-low-pass -1", " --window-low-pass fast", " --window-low-pass nan"}) {
    const Result u = run(q(rec) + " -o " + q(dir_ / "bad.csv") + bad);
    EXPECT_EQ(u.exit_code, 2) << bad;
    EXPECT_NE(u.err.find("--window-low-pass"), std::string::npos) << u.err;
  }
}

TEST_F(ReplayCli, SampleRateIsTheMedianTimeDifference) {
  // 285.714 Hz (BROAD's rate) with two dropped samples in the first rows: the median ignores them and
  // the rate is not snapped to a whole number.
  std::string text = kHeader + "\n";
  int k = 0;
  for (int i = 0; i < 300; ++i) {
    if (i == 5 || i == 40) ++k;  // a gap of two periods
    text += shortest((i + k) / 285.714) + ",0.1,0.2,0.3,0,0,9.81,0.1,0.2,0.3,0,0,9.81\n";
  }
  const fs::path in = file("rate.csv", text);
  const Result r = run(q(in) + " -o " + q(dir_ / "o.csv") + " --summary-json " + q(dir_ / "s.json"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string js = read_file(dir_ / "s.json");
  const std::string key = "\"sample_rate_hz\":";
  const std::size_t at = js.find(key);
  ASSERT_NE(at, std::string::npos) << js;
  double rate = 0.0;
  std::from_chars(js.data() + at + key.size(), js.data() + js.size(), rate);
  EXPECT_NEAR(rate, 285.714, 1e-6) << js;
  EXPECT_NE(r.err.find("sample rate:      285.714 Hz"), std::string::npos) << r.err;
}

TEST_F(ReplayCli, HeadingOption) {
  const fs::path six = file("six.csv", make_recording(150, 12));
  const fs::path nine = file("nine.csv", make_recording(150, 12, {false, true, {}}));
  Result r = run(q(six) + " --heading 9d");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find(six.string() + ":2: --heading 9d needs magnetometer columns"), std::string::npos) << r.err;
  r = run(q(nine) + " --heading 9d");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("heading:          9d"), std::string::npos) << r.err;
  r = run(q(six) + " --heading 6d --summary-json " + q(dir_ / "six.json"));
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("heading:          6d"), std::string::npos) << r.err;
  EXPECT_NE(read_file(dir_ / "six.json").find("\"heading\":\"6d\",\"heading_source\":\"option\""),
            std::string::npos);
  r = run(q(nine) + " --summary-json " + q(dir_ / "nine.json"));
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(read_file(dir_ / "nine.json").find("\"heading_source\":\"tracker_default\""), std::string::npos);
  r = run(q(six) + " --heading auto --side left");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("side:             left"), std::string::npos) << r.err;
}

TEST_F(ReplayCli, SharedArmRecordingRunsThrough) {
  const fs::path csv = fs::path(ELBOWCAL_SHARED_DATA_DIR) / "arm" / "qmt_right_arm.csv";
  if (!fs::exists(csv)) GTEST_SKIP() << "shared recording not found: " << csv;
  const fs::path out = dir_ / "qmt_out.csv";
  const fs::path summary = dir_ / "qmt_summary.json";
  const Result r = run(q(csv) + " -o " + q(out) + " --summary-json " + q(summary));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string in_text = read_file(csv);
  const std::string out_text = read_file(out);
  const std::vector<std::string> in_lines = split_lines(in_text);
  const std::vector<std::string> out_lines = split_lines(out_text);
  ASSERT_EQ(out_lines.size(), in_lines.size());  // both: header + one line per sample
  for (std::size_t i = 1; i < in_lines.size(); ++i) {
    const std::string tin = split_fields(in_lines[i])[0];
    const std::string tout = split_fields(out_lines[i])[0];
    double a = 0.0;
    double b = 1.0;
    std::from_chars(tin.data(), tin.data() + tin.size(), a);
    std::from_chars(tout.data(), tout.data() + tout.size(), b);
    ASSERT_EQ(a, b) << "line " << i + 1;
  }
  EXPECT_FALSE(mentions_non_finite(out_text));
  EXPECT_FALSE(mentions_non_finite(r.err)) << r.err;
  const std::string json = read_file(summary);
  EXPECT_NE(json.find("\"samples\":10000"), std::string::npos) << json;
  EXPECT_FALSE(mentions_non_finite(json)) << json;
}

// OpenAXES circle-100 (a real hinge): the robot first turns the whole arm at about 37 deg/s with the
// hinge still (0.95-2.4 s), then bends the hinge. With a constant gyro bias added (the values of a
// seeded draw of 1.5-2.5 deg/s per axis that showed it), the one-axis fit once took delta + pi during
// the common turn, called it hinge motion and gave flexion up to 22 deg at quality 0.99 while the
// hinge was still. Every confident row must be within 15 deg of the truth (re-zeroed at the tracker's
// zero pose, compared up to sign), biased or not.
TEST_F(ReplayCli, AWholeArmTurnIsNotHingeMotionWithBiasedGyros) {
  const fs::path csv = fs::path(ELBOWCAL_SHARED_DATA_DIR) / "rig" / "openaxes_circle-100.csv";
  if (!fs::exists(csv)) GTEST_SKIP() << "shared recording not found: " << csv;
  const double kDegToRad = 3.14159265358979323846 / 180.0;
  const double bias_dps[6] = {-1.55, -1.79, -2.04, 2.06, -1.60, -1.87};  // gyr1_xyz, gyr2_xyz
  const std::vector<std::string> in_lines = split_lines(read_file(csv));
  std::vector<std::string> names;
  std::size_t header = 0;
  while (header < in_lines.size() && in_lines[header].rfind("#", 0) == 0) ++header;
  ASSERT_LT(header, in_lines.size());
  names = split_fields(in_lines[header]);
  auto column = [&](const std::string& name) {
    for (std::size_t i = 0; i < names.size(); ++i) {
      if (names[i] == name) return static_cast<int>(i);
    }
    ADD_FAILURE() << csv << ": no column " << name;
    return 0;
  };
  const int gyro_columns[6] = {column("gyr1_x"), column("gyr1_y"), column("gyr1_z"),
                               column("gyr2_x"), column("gyr2_y"), column("gyr2_z")};
  const int truth_column = column("flexion_true_deg");
  std::string biased;
  std::vector<double> truth_deg;
  for (std::size_t i = 0; i < in_lines.size(); ++i) {
    if (i <= header) {
      biased += in_lines[i] + "\n";
      continue;
    }
    std::vector<std::string> f = split_fields(in_lines[i]);
    for (int k = 0; k < 6; ++k) {
      double v = 0.0;
      std::from_chars(f[gyro_columns[k]].data(), f[gyro_columns[k]].data() + f[gyro_columns[k]].size(), v);
      f[gyro_columns[k]] = shortest(v + bias_dps[k] * kDegToRad);
    }
    double truth = 0.0;
    std::from_chars(f[truth_column].data(), f[truth_column].data() + f[truth_column].size(), truth);
    truth_deg.push_back(truth);
    std::string line;
    for (std::size_t k = 0; k < f.size(); ++k) line += (k ? "," : "") + f[k];
    biased += line + "\n";
  }
  const fs::path biased_csv = dir_ / "circle100_biased.csv";
  write_file(biased_csv, biased);
  for (const fs::path& input : {csv, biased_csv}) {
    SCOPED_TRACE(input.string());
    const fs::path out = dir_ / (input.stem().string() + "_out.csv");
    const Result r = run(q(input) + " -o " + q(out) + " --quiet");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const std::vector<std::string> out_lines = split_lines(read_file(out));
    ASSERT_EQ(out_lines.size(), truth_deg.size() + 1);
    const std::vector<std::string> out_names = split_fields(out_lines[0]);
    const auto at = [&](const std::string& name) {
      return static_cast<std::size_t>(std::find(out_names.begin(), out_names.end(), name) - out_names.begin());
    };
    const std::size_t flexion = at("flexion_deg"), quality = at("quality");
    ASSERT_LT(flexion, out_names.size());
    ASSERT_LT(quality, out_names.size());
    // The zero pose is taken in the first 0.5 s of rest, where the truth is constant: re-zero at row 0.
    double sum_plus = 0.0, sum_minus = 0.0;
    std::vector<std::pair<double, double>> confident;  // (angle, truth)
    for (std::size_t i = 1; i < out_lines.size(); ++i) {
      const std::vector<std::string> f = split_fields(out_lines[i]);
      if (f[flexion].empty()) continue;
      double angle = 0.0, q_value = 0.0;
      std::from_chars(f[flexion].data(), f[flexion].data() + f[flexion].size(), angle);
      std::from_chars(f[quality].data(), f[quality].data() + f[quality].size(), q_value);
      const double truth = truth_deg[i - 1] - truth_deg[0];
      sum_plus += (angle - truth) * (angle - truth);
      sum_minus += (angle + truth) * (angle + truth);
      if (q_value >= 0.5) confident.emplace_back(angle, truth);
    }
    ASSERT_FALSE(confident.empty());
    const double sign = sum_plus <= sum_minus ? 1.0 : -1.0;
    int far = 0;
    for (const auto& [angle, truth] : confident) far += std::abs(angle - sign * truth) > 15.0 ? 1 : 0;
    EXPECT_EQ(far, 0) << "of " << confident.size() << " confident rows";
  }
}

}  // namespace
