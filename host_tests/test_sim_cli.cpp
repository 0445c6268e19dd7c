// Tests of the elbow-sim command line: byte-identical output per seed, refuses to overwrite, --no-mag,
// option validation with clear errors, stdout output. Runs the built binary; skips when it is absent.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>

#include "test_emulator.hpp"

namespace {

namespace fs = std::filesystem;

const std::string kBinary = std::string(ELBOWCAL_BINARY_DIR) + "/tools/elbow-sim";

class SimCliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(kBinary)) GTEST_SKIP() << kBinary << " is not built";
    char tmpl[] = "/tmp/elbowcal_simcli_XXXXXX";
    ASSERT_NE(mkdtemp(tmpl), nullptr);
    dir_ = tmpl;
  }
  void TearDown() override {
    if (!dir_.empty()) fs::remove_all(dir_);
  }
  std::string path(const std::string& name) const { return (dir_ / name).string(); }
  static std::string slurp(const std::string& p) {
    std::ifstream in(p, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }
  // Runs elbow-sim with `args`; stdout and stderr go to files. Returns the exit code.
  int run(const std::string& args) {
    // Cross builds: elbow-sim runs under the emulator (test_emulator.hpp).
    const std::string cmd = elbowcal::test::emulator_prefix() + kBinary + " " + args + " >" + path("stdout") + " 2>" + path("stderr");
    const int status = std::system(cmd.c_str());
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }
  std::string err() const { return slurp(path("stderr")); }
  std::string header_of(const std::string& file) const {
    std::istringstream in(slurp(file));
    std::string line;
    while (std::getline(in, line)) {
      if (!line.empty() && line[0] != '#') return line;
    }
    return "";
  }
  fs::path dir_;
};

TEST_F(SimCliTest, SameSeedSameBytesOtherSeedDiffers) {
  ASSERT_EQ(run("-o " + path("a.csv") + " --duration 6 --seed 5"), 0) << err();
  EXPECT_NE(err().find("seed 5"), std::string::npos) << err();
  EXPECT_NE(err().find("flexion axis"), std::string::npos) << err();
  ASSERT_EQ(run("-o " + path("b.csv") + " --duration 6 --seed 5"), 0) << err();
  ASSERT_EQ(run("-o " + path("c.csv") + " --duration 6 --seed 6"), 0) << err();
  const std::string a = slurp(path("a.csv"));
  EXPECT_GT(a.size(), 100000u);
  EXPECT_EQ(a, slurp(path("b.csv")));
  EXPECT_NE(a, slurp(path("c.csv")));
}

TEST_F(SimCliTest, RefusesToOverwrite) {
  { std::ofstream(path("keep.csv")) << "keep me\n"; }
  EXPECT_NE(run("-o " + path("keep.csv") + " --duration 1"), 0);
  EXPECT_NE(err().find(path("keep.csv")), std::string::npos) << err();
  EXPECT_EQ(slurp(path("keep.csv")), "keep me\n");
}

TEST_F(SimCliTest, ColumnsWithAndWithoutMagnetometer) {
  ASSERT_EQ(run("-o " + path("m.csv") + " --duration 1"), 0) << err();
  ASSERT_EQ(run("-o " + path("n.csv") + " --duration 1 --no-mag --side left"), 0) << err();
  const std::string with = header_of(path("m.csv"));
  const std::string without = header_of(path("n.csv"));
  for (const char* col : {"t,", "gyr1_x", "acc1_z", "gyr2_y", "acc2_x", "flexion_true_deg", "pronation_true_deg",
                          "flexion_axis_true_x", "pronation_axis_true_z"}) {
    EXPECT_NE(with.find(col), std::string::npos) << col;
    EXPECT_NE(without.find(col), std::string::npos) << col;
  }
  EXPECT_NE(with.find("mag1_x"), std::string::npos);
  EXPECT_NE(with.find("mag2_z"), std::string::npos);
  EXPECT_EQ(without.find("mag"), std::string::npos);
  EXPECT_NE(slurp(path("n.csv")).find("side=left"), std::string::npos);
}

TEST_F(SimCliTest, WritesToStdout) {
  ASSERT_EQ(run("-o - --duration 0.5 --rate 50"), 0) << err();
  const std::string out = slurp(path("stdout"));
  std::istringstream in(out);
  std::string line;
  int rows = 0;
  bool header = false;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    if (!header) {
      header = true;
      continue;
    }
    ++rows;
  }
  EXPECT_EQ(rows, 25);
  EXPECT_EQ(err().find("t,gyr1"), std::string::npos) << "the summary goes to stderr only";
}

TEST_F(SimCliTest, BadOptionsGiveClearErrors) {
  struct Case {
    std::string args;
    std::string expected;
  };
  const Case cases[] = {
      {"--duration 5", "missing -o"},
      {"-o " + path("x.csv") + " --duration -1", "--duration"},
      {"-o " + path("x.csv") + " --duration abc", "'abc'"},
      {"-o " + path("x.csv") + " --rate 0", "--rate"},
      {"-o " + path("x.csv") + " --seed -3", "--seed"},
      {"-o " + path("x.csv") + " --side middle", "'middle'"},
      {"-o " + path("x.csv") + " --speed 0", "--speed"},
      {"-o " + path("x.csv") + " --gyro-noise-dps nan", "--gyro-noise-dps"},
      {"-o " + path("x.csv") + " --mag-disturbance elbow:1:2:3", "'upper' or 'fore'"},
      {"-o " + path("x.csv") + " --mag-disturbance fore:1:2", "START:DURATION"},
      {"-o " + path("x.csv") + " --mag-disturbance fore:1:0:40", "DURATION"},
      {"-o " + path("x.csv") + " --mag-disturbance fore:1:2:400", "ANGLE_DEG"},
      {"-o " + path("x.csv") + " --mag-disturbance fore:1:2:40:sideways", "'sideways'"},
      {"-o " + path("x.csv") + " --frobnicate", "unknown option '--frobnicate'"},
      {"-o " + path("x.csv") + " --no-mag=1", "--no-mag"},
      {"-o " + path("x.csv") + " --duration", "missing value"},
      {"-o " + path("x.csv") + " --phase still:2:3", "must start after the start ramp"},
      {"-o " + path("x.csv") + " --phase frozen:10:3", "'frozen'"},
      {"-o " + path("x.csv") + " --phase still:10", "START:DURATION"},
      {"-o " + path("x.csv") + " --phase still:10:5 --phase flexion-only:12:5", "overlap"},
      {"-o " + path("x.csv") + " --duration 4 --rest 5", "--rest 5 s is longer than --duration 4 s"},
      {"-o " + path("x.csv") + " --rest 50", "--rest 50 s is longer than --duration 40 s"},
      {"-o " + path("x.csv") + " --soft-tissue-deg -1", "--soft-tissue-deg: expected a number in [0, 10], got '-1'"},
      {"-o " + path("x.csv") + " --soft-tissue-deg 12", "--soft-tissue-deg: expected a number in [0, 10], got '12'"},
      {"-o " + path("x.csv") + " --soft-tissue-deg two", "got 'two'"},
      {"-o " + path("x.csv") + " --soft-tissue-hz 0", "--soft-tissue-hz: expected a number in (0, 100], got '0'"},
      {"-o " + path("x.csv") + " --soft-tissue-hz inf", "--soft-tissue-hz: expected a number in (0, 100], got 'inf'"},
      {"-o " + path("x.csv") + " --soft-tissue-deg 2 --soft-tissue-hz 40",
       "--soft-tissue-hz 40: the band reaches 52 Hz, not below half of --rate 100 Hz"},
  };
  for (const Case& c : cases) {
    EXPECT_EQ(run(c.args), 2) << c.args;
    EXPECT_NE(err().find(c.expected), std::string::npos) << c.args << " -> " << err();
    EXPECT_FALSE(fs::exists(path("x.csv"))) << c.args;
  }
  EXPECT_EQ(run("--help"), 0);
  EXPECT_NE(slurp(path("stdout")).find("--mag-disturbance"), std::string::npos);
  EXPECT_NE(slurp(path("stdout")).find("--soft-tissue-deg"), std::string::npos);
  EXPECT_NE(slurp(path("stdout")).find("--soft-tissue-hz"), std::string::npos);
}

TEST_F(SimCliTest, RestAsLongAsTheDurationIsAccepted) {
  EXPECT_EQ(run("-o " + path("r.csv") + " --duration 4 --rest 4"), 0) << err();
}

// A write failure (here the file size limit, with SIGXFSZ ignored so that write() fails with EFBIG)
// leaves no partial file: the output exists exactly when the run succeeded.
TEST_F(SimCliTest, WriteFailureRemovesThePartialFile) {
  const std::string cmd = std::string("trap '' XFSZ; ulimit -f 20; exec ") + elbowcal::test::emulator_prefix() + kBinary +
                          " -o " + path("big.csv") + " --duration 40 2>" + path("stderr");
  std::string shell = "sh -c \"";
  shell += cmd;
  shell += '"';
  const int status = std::system(shell.c_str());
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 1) << err();
  EXPECT_NE(err().find("write failed"), std::string::npos) << err();
  EXPECT_NE(err().find("removed"), std::string::npos) << err();
  EXPECT_FALSE(fs::exists(path("big.csv")));
}

TEST_F(SimCliTest, SigtermMidRunRemovesThePartialFile) {
  // Under qemu-user (cross builds) the forked program did not start within the test's deadlines; the
  // host build runs this test.
  if (!elbowcal::test::emulator_argv().empty()) GTEST_SKIP() << "signal test runs on host builds only";
  const pid_t pid = ::fork();
  if (pid == 0) {
    const std::string cmd = std::string("exec ") + elbowcal::test::emulator_prefix() + kBinary + " -o " + path("long.csv") +
                            " --duration 100000 2>/dev/null";
    ::execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30 * elbowcal::test::slowdown());
  std::error_code ec;
  while (!(fs::exists(path("long.csv")) && fs::file_size(path("long.csv"), ec) > 100000) &&
         std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_TRUE(fs::exists(path("long.csv")));
  ::kill(pid, SIGTERM);
  int status = 0;
  ::waitpid(pid, &status, 0);
  EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGTERM) << status;
  EXPECT_FALSE(fs::exists(path("long.csv")));
}

TEST_F(SimCliTest, MagDisturbanceIsRecordedInTheHeader) {
  ASSERT_EQ(run("-o " + path("d.csv") + " --duration 12 --mag-disturbance fore:2:8:40 "
                "--mag-disturbance=upper:1:3:-20:east"), 0) << err();
  const std::string text = slurp(path("d.csv"));
  EXPECT_NE(text.find("# mag_disturbance=fore:2:8:40:up"), std::string::npos);
  EXPECT_NE(text.find("# mag_disturbance=upper:1:3:-20:east"), std::string::npos);
  EXPECT_NE(err().find("mag disturbance at fore"), std::string::npos) << err();
}

TEST_F(SimCliTest, PhasesAreRecordedInTheHeader) {
  ASSERT_EQ(run("-o " + path("p.csv") + " --duration 30 --phase still:8:4 --phase flexion-only:15:6"), 0) << err();
  const std::string text = slurp(path("p.csv"));
  EXPECT_NE(text.find("# phase=still:8:4"), std::string::npos);
  EXPECT_NE(text.find("# phase=flexion-only:15:6"), std::string::npos);
  EXPECT_NE(err().find("phase still: 8..12 s"), std::string::npos) << err();
}

// The soft-tissue option is recorded in the header and the summary when on; off (also an explicit
// --soft-tissue-deg 0 with another frequency) the recording is byte-identical to the default one.
TEST_F(SimCliTest, SoftTissueIsRecordedAndOffChangesNothing) {
  ASSERT_EQ(run("-o " + path("w.csv") + " --duration 8 --seed 3 --soft-tissue-deg 1.5 --soft-tissue-hz=12"), 0)
      << err();
  const std::string wobbly = slurp(path("w.csv"));
  EXPECT_NE(wobbly.find("# soft_tissue_deg=1.5 soft_tissue_hz=12 soft_tissue_relative_bandwidth=0.3"),
            std::string::npos);
  EXPECT_NE(err().find("soft tissue: 1.5 deg RMS per axis, 8.4..15.6 Hz"), std::string::npos) << err();
  ASSERT_EQ(run("-o " + path("r.csv") + " --duration 8 --seed 3"), 0) << err();
  ASSERT_EQ(run("-o " + path("o.csv") + " --duration 8 --seed 3 --soft-tissue-deg 0 --soft-tissue-hz 30"), 0) << err();
  const std::string rigid = slurp(path("r.csv"));
  EXPECT_EQ(slurp(path("o.csv")), rigid);
  EXPECT_EQ(rigid.find("soft_tissue"), std::string::npos);
  EXPECT_NE(wobbly, rigid);
}

}  // namespace
