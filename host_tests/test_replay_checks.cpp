// elbow-replay's input checks (issue 14): recordings that are valid CSV but wrong. Each test takes a
// simulated recording (elbow-sim), makes one mistake a user would make, and checks the warning or
// error, its line numbers and the options it names. Also the files: a truncated last line, CR-only
// line ends, a directory, and a signal mid-run. Runs the built binaries; skips when they are absent.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "test_emulator.hpp"
#include "test_dir.hpp"

namespace {

namespace fs = std::filesystem;

const std::string kReplay = ELBOWCAL_BINARY_DIR "/tools/elbow-replay";
const std::string kSim = ELBOWCAL_BINARY_DIR "/tools/elbow-sim";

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

// Appended piecewise: GCC 12's aarch64 -O3 flags `"'" + std::string + "'"` with a false -Wrestrict.
std::string q(const fs::path& p) {
  std::string quoted(1, '\'');
  quoted += p.string();
  quoted += '\'';
  return quoted;
}

std::vector<std::string> split(const std::string& text, char sep) {
  std::vector<std::string> out;
  std::size_t start = 0;
  for (;;) {
    const std::size_t at = text.find(sep, start);
    out.push_back(text.substr(start, at == std::string::npos ? std::string::npos : at - start));
    if (at == std::string::npos) break;
    start = at + 1;
  }
  return out;
}

std::string join(const std::vector<std::string>& fields, char sep) {
  std::string s;
  for (std::size_t i = 0; i < fields.size(); ++i) {
    if (i) s += sep;
    s += fields[i];
  }
  return s;
}

std::string number(double v) {
  std::ostringstream o;
  o.precision(17);
  o << v;
  return o.str();
}

/// A recording CSV split into comment lines, header and rows; edits by column name.
struct Csv {
  std::vector<std::string> comments;
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  std::size_t first_row_line = 0;  ///< 1-based line of rows[0] in the text

  static Csv parse(const std::string& text) {
    Csv c;
    std::vector<std::string> lines = split(text, '\n');
    if (!lines.empty() && lines.back().empty()) lines.pop_back();
    std::size_t i = 0;
    while (i < lines.size() && !lines[i].empty() && lines[i][0] == '#') c.comments.push_back(lines[i++]);
    c.header = split(lines[i++], ',');
    c.first_row_line = i + 1;
    for (; i < lines.size(); ++i) c.rows.push_back(split(lines[i], ','));
    return c;
  }
  std::size_t col(const std::string& name) const {
    const auto it = std::find(header.begin(), header.end(), name);
    EXPECT_NE(it, header.end()) << name;
    return static_cast<std::size_t>(it - header.begin());
  }
  void scale(const std::vector<std::string>& names, double k) {
    for (const std::string& n : names) {
      const std::size_t c = col(n);
      for (auto& r : rows) r[c] = number(std::stod(r[c]) * k);
    }
  }
  void swap_columns(const std::string& a, const std::string& b) { std::swap(header[col(a)], header[col(b)]); }
  std::string text() const {
    std::string s;
    for (const std::string& c : comments) s += c + "\n";
    s += join(header, ',') + "\n";
    for (const auto& r : rows) s += join(r, ',') + "\n";
    return s;
  }
};

const std::vector<std::string> kGyroColumns = {"gyr1_x", "gyr1_y", "gyr1_z", "gyr2_x", "gyr2_y", "gyr2_z"};
const std::vector<std::string> kAccColumns = {"acc1_x", "acc1_y", "acc1_z", "acc2_x", "acc2_y", "acc2_z"};

class ReplayChecks : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(kReplay) || !fs::exists(kSim)) GTEST_SKIP() << "elbow-replay or elbow-sim not built";
    dir_ = elbowcal::test::make_test_dir("elbowcal_checks_");
  }
  void TearDown() override {
    if (!dir_.empty()) fs::remove_all(dir_);
  }

  struct Result {
    int exit_code = -1;
    std::string out;
    std::string err;
    std::string summary;  ///< the --summary-json file, when written
  };

  /// A simulated recording (40 s, 6D, seed as given).
  Csv simulated(int seed, const std::string& extra = "--no-mag") {
    std::string name = "sim";
    name += std::to_string(seed);
    name += ".csv";
    const fs::path p = dir_ / name;
    fs::remove(p);
    const std::string cmd = elbowcal::test::emulator_prefix() + q(kSim) + " -o " + q(p) + " --seed " +
                            std::to_string(seed) + " " + extra + " 2>/dev/null";
    EXPECT_EQ(std::system(cmd.c_str()), 0);
    return Csv::parse(read_file(p));
  }

  /// Replays `text` (written to in.csv) with `args`; the output goes to out.csv, the summary to s.json.
  Result replay(const std::string& text, const std::string& args = "") {
    const fs::path in = dir_ / "in.csv";
    fs::remove(in);
    write_file(in, text);
    return replay_path(in, args);
  }
  Result replay_path(const fs::path& in, const std::string& args = "") {
    const fs::path out = dir_ / "out.csv";
    const fs::path summary = dir_ / "s.json";
    const fs::path err = dir_ / "err.txt";
    fs::remove(out);
    fs::remove(summary);
    const std::string cmd = elbowcal::test::emulator_prefix() + q(kReplay) + " " + q(in) + " -o " + q(out) +
                            " --summary-json " + q(summary) + " " + args + " </dev/null 2>" + q(err);
    const int status = std::system(cmd.c_str());
    Result r;
    r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    r.out = fs::exists(out) ? read_file(out) : std::string();
    r.err = read_file(err);
    r.summary = fs::exists(summary) ? read_file(summary) : std::string();
    if (r.exit_code != 0) {
      EXPECT_FALSE(fs::exists(out)) << "a failed run leaves no output";
      EXPECT_FALSE(fs::exists(summary)) << "a failed run leaves no summary";
    }
    return r;
  }

  fs::path dir_;
};

bool has(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

TEST_F(ReplayChecks, CleanSimulationsGiveNoWarning) {
  for (int seed : {1, 2, 3}) {
    const Result r = replay(simulated(seed).text());
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_FALSE(has(r.err, "warning")) << "seed " << seed << ": " << r.err;
    EXPECT_TRUE(has(r.summary, "\"warnings\":[]")) << r.summary;
    EXPECT_TRUE(has(r.summary, "\"verdict\":\"as_labelled\"")) << "seed " << seed << ": " << r.summary;
  }
}

TEST_F(ReplayChecks, GyroInDegPerSecondIsAnErrorNamingTheOption) {
  Csv c = simulated(1);
  c.scale(kGyroColumns, 180.0 / 3.14159265358979323846);
  const Result r = replay(c.text());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(has(r.err, "look like deg/s")) << r.err;
  EXPECT_TRUE(has(r.err, "--gyro-unit deg/s")) << r.err;
  const Result fixed = replay(c.text(), "--gyro-unit deg/s");
  ASSERT_EQ(fixed.exit_code, 0) << fixed.err;
  EXPECT_FALSE(has(fixed.err, "warning")) << fixed.err;
  EXPECT_TRUE(has(fixed.summary, "\"zero_pose_taken\":true")) << fixed.summary;
  EXPECT_TRUE(has(fixed.summary, "\"gyro\":\"deg/s\"")) << fixed.summary;
  // Slow motion in deg/s stays under 35 "rad/s"; the gyro/gravity gain still shows it.
  Csv slow = simulated(3, "--no-mag --speed 0.2");
  slow.scale(kGyroColumns, 180.0 / 3.14159265358979323846);
  const Result s = replay(slow.text());
  EXPECT_EQ(s.exit_code, 1);
  EXPECT_TRUE(has(s.err, "IMU1: the gyro turns the gravity direction")) << s.err;
  EXPECT_TRUE(has(s.err, "times as fast as the accelerometer sees it turn")) << s.err;
  EXPECT_TRUE(has(s.err, "--gyro-unit deg/s")) << s.err;
  // Given as rad/s on purpose: a warning, not an error.
  const Result given = replay(c.text(), "--gyro-unit rad/s");
  EXPECT_EQ(given.exit_code, 0) << given.err;
  EXPECT_TRUE(has(given.err, "warning: IMU1: ")) << given.err;
  EXPECT_TRUE(has(given.err, "look like deg/s")) << given.err;
}

TEST_F(ReplayChecks, AccelerometerInGIsAnErrorNamingTheOption) {
  Csv c = simulated(2);
  c.scale(kAccColumns, 1.0 / 9.80665);
  const Result r = replay(c.text());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(has(r.err, "look like g, not m/s^2; give --acc-unit g")) << r.err;
  const Result fixed = replay(c.text(), "--acc-unit g");
  ASSERT_EQ(fixed.exit_code, 0) << fixed.err;
  EXPECT_FALSE(has(fixed.err, "warning")) << fixed.err;
  EXPECT_TRUE(has(fixed.summary, "\"zero_pose_taken\":true")) << fixed.summary;
}

TEST_F(ReplayChecks, AccelerometerScaleOffIsAWarning) {
  Csv c = simulated(3);
  c.scale({"acc2_x", "acc2_y", "acc2_z"}, 0.5);  // a DSO32 read with a DSO's scale
  const Result r = replay(c.text(), "--acc-unit m/s2");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(has(r.err, "IMU2 |acc| has a median of 4.9")) << r.err;
  EXPECT_TRUE(has(r.summary, "\"check\":\"acc_scale\"")) << r.summary;
}

TEST_F(ReplayChecks, FlippedAccelerometerAxisIsNamed) {
  for (const char* axis : {"acc1_y", "acc2_x"}) {
    Csv c = simulated(1);
    c.scale({axis}, -1.0);
    const Result r = replay(c.text());
    ASSERT_EQ(r.exit_code, 0) << r.err;
    std::string expected = axis;
    expected += " looks sign-flipped";
    EXPECT_TRUE(has(r.err, expected)) << r.err;
    EXPECT_TRUE(has(r.summary, "\"check\":\"acc_sign\"")) << r.summary;
  }
}

TEST_F(ReplayChecks, TimeInMillisecondsOrMicrosecondsIsAnErrorNamingTheOption) {
  Csv c = simulated(1);
  c.scale({"t"}, 1000.0);
  const Result ms = replay(c.text());
  EXPECT_EQ(ms.exit_code, 1);
  EXPECT_TRUE(has(ms.err, "a sample rate of 0.100 Hz: t looks like milliseconds")) << ms.err;
  EXPECT_TRUE(has(ms.err, "--time-unit ms")) << ms.err;
  const Result fixed = replay(c.text(), "--time-unit ms");
  ASSERT_EQ(fixed.exit_code, 0) << fixed.err;
  EXPECT_TRUE(has(fixed.err, "sample rate:      100.000 Hz")) << fixed.err;
  EXPECT_TRUE(has(fixed.summary, "\"gap_count\":0")) << fixed.summary;
  EXPECT_TRUE(has(fixed.out, "\n39.99")) << "the output's t is in seconds";
  c.scale({"t"}, 1000.0);
  const Result us = replay(c.text());
  EXPECT_EQ(us.exit_code, 1);
  EXPECT_TRUE(has(us.err, "t looks like microseconds, not seconds; give --time-unit us")) << us.err;
}

TEST_F(ReplayChecks, GapIsReportedWithItsLineAndRestartsTheTracker) {
  Csv c = simulated(1);
  const std::size_t t = c.col("t");
  const std::size_t gap_row = 2500;  // t = 25 s, long after convergence
  for (std::size_t i = gap_row; i < c.rows.size(); ++i) c.rows[i][t] = number(std::stod(c.rows[i][t]) + 3600.0);
  const Result r = replay(c.text());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string line = std::to_string(c.first_row_line + gap_row);
  EXPECT_TRUE(has(r.err, "1 gap in time")) << r.err;
  EXPECT_TRUE(has(r.err, "line " + line + " (t 24.990 -> 3625.000 s)")) << r.err;
  EXPECT_TRUE(has(r.summary, "\"gap_count\":1,\"gaps\":[{\"line\":" + line)) << r.summary;
  // The output row after the gap comes from a fresh tracker: zeroing, no angles.
  const std::vector<std::string> out = split(r.out, '\n');
  ASSERT_GT(out.size(), gap_row + 1);
  const std::vector<std::string> before = split(out[gap_row], ',');  // out[0] is the header
  const std::vector<std::string> after = split(out[gap_row + 1], ',');
  EXPECT_EQ(before[10], "tracking") << out[gap_row];
  EXPECT_EQ(after[10], "zeroing") << out[gap_row + 1];
  EXPECT_EQ(after[1], "") << "no angle right after a gap";
}

TEST_F(ReplayChecks, ValuesBeyondFullScaleAreCountedBadSamples) {
  Csv c = simulated(2);
  c.rows[1000][c.col("gyr1_x")] = "1e308";
  c.rows[1100][c.col("acc2_z")] = "400";   // over 32 g
  c.rows[1200][c.col("gyr2_y")] = "-80";   // over 4000 deg/s
  const Result r = replay(c.text());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string line = std::to_string(c.first_row_line + 1000);
  EXPECT_TRUE(has(r.err, "3 rows beyond any sensor's full scale")) << r.err;
  EXPECT_TRUE(has(r.err, "the first at line " + line + " (gyr1_x)")) << r.err;
  EXPECT_TRUE(has(r.summary, "\"beyond_full_scale_rows\":3,\"first_beyond_full_scale_line\":" + line)) << r.summary;
  const std::vector<std::string> out = split(r.out, '\n');
  for (std::size_t row : {1000u, 1100u, 1200u}) {
    const std::vector<std::string> f = split(out[row + 1], ',');
    EXPECT_EQ(f[12], "bad_sample") << out[row + 1];
    EXPECT_EQ(f[1], "") << out[row + 1];
  }
  EXPECT_FALSE(has(r.out, "nan")) << "never NaN";
  EXPECT_FALSE(has(r.out, "inf"));
}

TEST_F(ReplayChecks, SwappedImusAreDetected) {
  for (int seed : {1, 2, 3}) {
    Csv c = simulated(seed);
    for (const char* s : {"gyr%_x", "gyr%_y", "gyr%_z", "acc%_x", "acc%_y", "acc%_z"}) {
      std::string a = s, b = s;
      a[3] = '1';
      b[3] = '2';
      c.swap_columns(a, b);
    }
    const Result r = replay(c.text());
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_TRUE(has(r.err, "IMU1 and IMU2 look swapped")) << "seed " << seed << ": " << r.err;
    EXPECT_TRUE(has(r.summary, "\"verdict\":\"swapped\"")) << r.summary;
  }
}

TEST_F(ReplayChecks, UnitOptionsRejectUnknownValues) {
  const std::string text = simulated(1).text();
  for (const char* args : {"--gyro-unit dps", "--acc-unit m/s^2", "--time-unit sec", "--time-unit"}) {
    const Result r = replay(text, args);
    EXPECT_EQ(r.exit_code, 2) << args;
    EXPECT_TRUE(has(r.err, "must be")) << r.err;
  }
}

TEST_F(ReplayChecks, TruncatedLastLineReplaysTheRowsBeforeIt) {
  const std::string full = simulated(1).text();
  const std::size_t last = full.rfind('\n', full.size() - 2);  // start of the last row
  const std::string cut = full.substr(0, last + 1 + 17);        // mid-row, no newline
  const Result r = replay(cut);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(has(r.err, "truncated line: expected")) << r.err;
  EXPECT_TRUE(has(r.err, "cut mid-row")) << r.err;
  EXPECT_TRUE(has(r.summary, "\"last_line_truncated\":true")) << r.summary;
  EXPECT_TRUE(has(r.summary, "\"samples\":3999,")) << r.summary;
  EXPECT_EQ(split(r.out, '\n').size(), 1u + 3999u + 1u);  // header, rows, the empty tail
  // A field cut to nothing but a sign is a cut row too.
  const Result sign = replay(full.substr(0, last + 1) + "39.99,-");
  EXPECT_EQ(sign.exit_code, 0) << sign.err;
  // With its newline the same short line is a malformed row: an error.
  const Result bad = replay(cut + "\n");
  EXPECT_EQ(bad.exit_code, 1) << bad.err;
}

TEST_F(ReplayChecks, CrOnlyLineEndsAreNamed) {
  std::string text = simulated(1).text();
  std::replace(text.begin(), text.end(), '\n', '\r');
  const Result r = replay(text.substr(0, 60000));  // under the line limit
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(has(r.err, "line ends are CR only")) << r.err;
  const Result big = replay(text);  // over 64 KiB in one "line"
  EXPECT_EQ(big.exit_code, 1);
  EXPECT_TRUE(has(big.err, "line ends are CR only")) << big.err;
}

TEST_F(ReplayChecks, DirectoryInputIsNamed) {
  const Result r = replay_path(dir_);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(has(r.err, "is a directory")) << r.err;
  EXPECT_FALSE(has(r.err, "read error")) << r.err;
}

/// Starts `command` (through sh, exec'd so the signal reaches the program) with stdin from a FIFO,
/// writes `input` into it and keeps it open, then sends `sig` once `ready` holds. Returns the status.
int signal_mid_run(const std::string& command, const fs::path& fifo, const std::string& input, int sig,
                   const std::function<bool()>& ready) {
  EXPECT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  const pid_t pid = ::fork();
  if (pid == 0) {
    std::string cmd = "exec ";
    cmd += command;
    cmd += " <";
    cmd += q(fifo);
    ::execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  // Non-blocking until the program opens its end: a child that never starts fails the test, not hangs it.
  int fd = -1;
  const auto open_deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while ((fd = ::open(fifo.c_str(), O_WRONLY | O_NONBLOCK)) < 0 && std::chrono::steady_clock::now() < open_deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_GE(fd, 0) << "the program never opened its input";
  if (fd < 0) {
    ::kill(pid, SIGKILL);
    int ignored = 0;
    ::waitpid(pid, &ignored, 0);
    return -1;
  }
  ::fcntl(fd, F_SETFL, ::fcntl(fd, F_GETFL) & ~O_NONBLOCK);
  std::size_t done = 0;
  while (done < input.size()) {
    const ssize_t n = ::write(fd, input.data() + done, input.size() - done);
    if (n <= 0) break;
    done += static_cast<std::size_t>(n);
  }
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30 * elbowcal::test::slowdown());
  while (!ready() && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  ::kill(pid, sig);
  int status = 0;
  ::waitpid(pid, &status, 0);
  ::close(fd);
  return status;
}

TEST_F(ReplayChecks, SignalMidRunLeavesNoPartialOutput) {
  // Under qemu-user (cross builds) the forked program did not start within the test's deadlines; the
  // host build runs this test.
  if (!elbowcal::test::emulator_argv().empty()) GTEST_SKIP() << "signal test runs on host builds only";
  const std::string text = simulated(1).text();
  for (const int sig : {SIGTERM, SIGINT}) {
    const fs::path out = dir_ / "out.csv";
    const fs::path summary = dir_ / "s.json";
    const fs::path fifo = dir_ / "in.fifo";
    fs::remove(out);
    fs::remove(summary);
    fs::remove(fifo);
    const std::string cmd = elbowcal::test::emulator_prefix() + q(kReplay) + " - -o " + q(out) +
                            " --summary-json " + q(summary) + " 2>/dev/null";
    // Ready once the output holds rows (the replay then waits for more input).
    const int status = signal_mid_run(cmd, fifo, text, sig, [&] {
      std::error_code ec;
      return fs::exists(out) && fs::file_size(out, ec) > 100000;
    });
    EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == sig) << "status " << status;
    EXPECT_FALSE(fs::exists(out)) << "signal " << sig << " left the partial output";
    EXPECT_FALSE(fs::exists(summary));
    // A re-run is not refused.
    const Result again = replay(text);
    EXPECT_EQ(again.exit_code, 0) << again.err;
  }
}

}  // namespace
