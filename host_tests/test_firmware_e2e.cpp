// End-to-end tests of the elbowd binary on the simulated board:
//  - determinism: `elbowd --simulate` writes its raw log and its live angles; `elbow-replay` on the
//    raw log reproduces the same output, and the same core run in-process on the raw log reproduces
//    elbowd's full-precision output bit for bit;
//  - SIGTERM flushes everything; SIGKILL loses at most the last second of the raw log;
//  - SIGUSR1 re-zeroes; the raw log never overwrites a file; --check-config exit codes.
#include <gtest/gtest.h>

#include <algorithm>

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <signal.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "elbowcal/firmware/pairing.hpp"
#include "elbowcal/recording/output_csv.hpp"
#include "elbowcal/recording/recording_reader.hpp"
#include "elbowcal/tracker.hpp"
#include "test_emulator.hpp"

extern char** environ;

namespace {

using namespace elbowcal;

const std::string kElbowd = std::string(ELBOWCAL_BINARY_DIR) + "/firmware/elbowd";
const std::string kReplay = std::string(ELBOWCAL_BINARY_DIR) + "/tools/elbow-replay";

bool exists(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0;
}

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) out.push_back(line);
  return out;
}

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> f;
  std::string cur;
  for (char c : line) {
    if (c == ',') {
      f.push_back(cur);
      cur.clear();
    } else {
      cur += c;
    }
  }
  f.push_back(cur);
  return f;
}

struct TempDir {
  TempDir() {
    char tmpl[] = "/tmp/elbowd-test-XXXXXX";
    path = ::mkdtemp(tmpl);
  }
  ~TempDir() { std::system(("rm -rf '" + path + "'").c_str()); }
  std::string operator/(const std::string& name) const { return path + "/" + name; }
  std::string path;
};

// Starts argv with stdout/stderr redirected to files; returns the pid. In a cross build the built
// program (elbowd or elbow-replay, wherever it is in args: setpriv may come first) runs under the
// emulator, so its pid is the emulator's, which passes signals on to the program.
pid_t spawn(const std::vector<std::string>& args, const std::string& out_path, const std::string& err_path) {
  std::vector<std::string> words = args;
  for (auto it = words.begin(); it != words.end(); ++it) {
    if (*it == kElbowd || *it == kReplay) {
      const std::vector<std::string> emulator = test::emulator_argv();
      words.insert(it, emulator.begin(), emulator.end());
      break;
    }
  }
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_addopen(&fa, 2, err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  std::vector<char*> argv;
  for (const auto& a : words) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  pid_t pid = -1;
  // spawnp: the emulator is named without its path ("qemu-aarch64"); the programs have absolute paths.
  const int rc = posix_spawnp(&pid, argv[0], &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  return rc == 0 ? pid : -1;
}

// Waits for pid with a timeout; returns the wait status or -1 (then the child is killed).
int wait_for(pid_t pid, double timeout_s) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  int status = 0;
  while (std::chrono::steady_clock::now() < deadline) {
    if (::waitpid(pid, &status, WNOHANG) == pid) return status;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ::kill(pid, SIGKILL);
  ::waitpid(pid, &status, 0);
  return -1;
}

int run(const std::vector<std::string>& args, const std::string& out_path, const std::string& err_path,
        double timeout_s = 120.0) {
  const pid_t pid = spawn(args, out_path, err_path);
  if (pid < 0) return -1;
  const int status = wait_for(pid, timeout_s);
  return (status >= 0 && WIFEXITED(status)) ? WEXITSTATUS(status) : -1;
}

// Decimals per output column, as OutputCsvWriter's default precision writes them (-1: shortest; -2: text).
int default_decimals(const std::string& column) {
  const recording::OutputPrecision p;
  if (column == "t") return -1;
  if (column == "state" || column == "hold" || column == "heading_source") return -2;
  if (column.rfind("axis", 0) == 0) return p.axis_decimals;
  if (column == "quality" || column == "heading_rating") return p.quality_decimals;
  return p.angle_decimals;
}

// Replays the raw log through the core in this process (as elbow-replay does) and formats the output
// at full precision.
std::string replay_in_process(const std::string& raw_path, ArmSide side, bool honour_rezero = true) {
  std::string error;
  auto reader = recording::RecordingReader::open(raw_path, error);
  EXPECT_TRUE(reader) << error;
  if (!reader) return "";
  TrackerParams params;
  params.sample_rate_hz = firmware::kTickRate_hz;
  params.side = side;
  ElbowTracker tracker(params);
  std::FILE* mem = std::tmpfile();
  recording::OutputCsvWriter writer(mem, recording::OutputFormat::csv, {-1, -1, -1});
  writer.write_header();
  recording::RecordingRow row;
  while (reader->next(row) == recording::ReadStatus::row) {
    EXPECT_TRUE(row.sample_finite) << "line " << row.line;
    if (row.rezero && honour_rezero) tracker.request_rezero();
    const recording::OutputRecord rec = recording::make_output_record(tracker.tick(row.sample));
    writer.write(rec);
  }
  EXPECT_EQ(reader->error(), "");
  writer.finish();
  std::rewind(mem);
  std::string text;
  char buf[65536];
  std::size_t n = 0;
  while ((n = std::fread(buf, 1, sizeof buf, mem)) > 0) text.append(buf, n);
  std::fclose(mem);
  return text;
}

// elbow-replay's output (default precision) against elbowd's --full-precision live output: every
// field equals elbowd's value written the way the replay writes it.
void expect_replay_matches(const std::vector<std::string>& live_lines, const std::vector<std::string>& rep,
                           const std::string& label) {
  ASSERT_EQ(rep.size(), live_lines.size()) << label;
  ASSERT_EQ(rep[0], live_lines[0]) << label;  // same header
  const std::vector<std::string> columns = split(rep[0]);
  for (std::size_t i = 1; i < rep.size(); ++i) {
    const auto a = split(live_lines[i]);
    const auto b = split(rep[i]);
    ASSERT_EQ(a.size(), columns.size());
    ASSERT_EQ(b.size(), columns.size());
    for (std::size_t c = 0; c < columns.size(); ++c) {
      const int d = default_decimals(columns[c]);
      std::string expect = a[c];
      if (d >= 0 && !a[c].empty()) {
        expect.clear();
        recording::append_fixed(expect, std::strtod(a[c].c_str(), nullptr), d);
      }
      ASSERT_EQ(b[c], expect) << label << " row " << i << " column " << columns[c];
    }
  }
}

TEST(FirmwareE2E, SimulateThenReplayIsBitIdentical) {
  ASSERT_TRUE(exists(kElbowd)) << kElbowd;
  for (uint64_t seed : {1u, 2u, 3u}) {
    TempDir dir;
    const std::string raw = dir / "raw.csv";
    const std::string live = dir / "live.csv";
    // Faster than real time; on a loaded host the simulated board may lose samples and ticks (they are
    // counted), which must not matter: the raw log holds exactly what the tracker consumed.
    const int rc = run({kElbowd, "--simulate", "--duration", "25", "--speed", "10", "--seed", std::to_string(seed),
                        "--full-precision", "--raw-log", raw, "--no-realtime"},
                       live, dir / "elbowd.err");
    ASSERT_EQ(rc, 0) << read_file(dir / "elbowd.err");
    const std::vector<std::string> live_lines = lines_of(read_file(live));
    ASSERT_GT(live_lines.size(), 500u) << read_file(dir / "elbowd.err");

    // 1. The core on the raw log, in this process: bit-identical to elbowd's live output.
    const std::vector<std::string> mine = lines_of(replay_in_process(raw, ArmSide::right));
    ASSERT_EQ(mine.size(), live_lines.size());
    for (std::size_t i = 0; i < mine.size(); ++i) ASSERT_EQ(mine[i], live_lines[i]) << "seed " << seed << " row " << i;

    // 2. The elbow-replay binary on the raw log: every field equals elbowd's value written the way
    //    the replay writes it (its default precision).
    if (!exists(kReplay)) {
      GTEST_SKIP() << "elbow-replay not built (" << kReplay << "); the in-process replay above passed";
    }
    const std::string replayed = dir / "replayed.csv";
    ASSERT_EQ(run({kReplay, raw, "-o", replayed, "--quiet"}, dir / "replay.out", dir / "replay.err"), 0)
        << read_file(dir / "replay.err");
    expect_replay_matches(live_lines, lines_of(read_file(replayed)), "seed " + std::to_string(seed));
  }
}

TEST(FirmwareE2E, ConfiguredHeadingModeReachesTheTracker) {
  // tracker.heading (and side) in the config reach the tracker: with magnetometers on both simulated
  // IMUs, "6d" takes the heading from the constraint on every row, "9d" from the magnetometers. The
  // raw log names both, and elbow-replay adopts them: its output equals elbowd's without options.
  ASSERT_TRUE(exists(kElbowd)) << kElbowd;
  for (const char* mode : {"6d", "9d"}) {
    TempDir dir;
    {
      std::ofstream(dir / "c.toml") << "[imu.upper]\nmag_enabled = true\n[imu.fore]\nmag_enabled = true\n"
                                    << "[tracker]\nside = \"left\"\nheading = \"" << mode << "\"\n";
    }
    const std::string raw = dir / "raw.csv";
    const std::string live = dir / "live.csv";
    const int rc = run({kElbowd, "--config", dir / "c.toml", "--simulate", "--duration", "12", "--speed", "10",
                        "--seed", "4", "--raw-log", raw, "--no-realtime", "--full-precision"},
                       live, dir / "elbowd.err");
    ASSERT_EQ(rc, 0) << read_file(dir / "elbowd.err");
    const std::vector<std::string> out = lines_of(read_file(live));
    ASSERT_GT(out.size(), 100u);
    const std::vector<std::string> columns = split(out[0]);
    const auto it = std::find(columns.begin(), columns.end(), "heading_source");
    ASSERT_NE(it, columns.end()) << out[0];
    const std::size_t c = static_cast<std::size_t>(it - columns.begin());
    const std::string expect = std::string(mode) == "6d" ? "constraint" : "magnetometer";
    for (std::size_t i = 1; i < out.size(); ++i) ASSERT_EQ(split(out[i])[c], expect) << mode << " row " << i;
    EXPECT_NE(read_file(raw).find(std::string("side left, heading ") + mode), std::string::npos) << mode;
    if (!exists(kReplay)) GTEST_SKIP() << "elbow-replay not built (" << kReplay << ")";
    const std::string replayed = dir / "replayed.csv";
    ASSERT_EQ(run({kReplay, raw, "-o", replayed, "--summary-json", dir / "s.json"}, dir / "replay.out",
                  dir / "replay.err"),
              0)
        << read_file(dir / "replay.err");
    expect_replay_matches(out, lines_of(read_file(replayed)), mode);
    const std::string summary = read_file(dir / "s.json");
    EXPECT_NE(summary.find("\"heading_source\":\"recording\""), std::string::npos) << summary;
    EXPECT_NE(summary.find("\"side_source\":\"recording\""), std::string::npos) << summary;
  }
}

std::size_t data_rows(const std::string& csv_text) {
  std::size_t n = 0;
  for (const auto& l : lines_of(csv_text)) {
    if (!l.empty() && l[0] != '#' && l[0] != 't') ++n;
  }
  return n;
}

TEST(FirmwareE2E, SigtermFlushesEverything) {
  TempDir dir;
  const std::string raw = dir / "raw.csv";
  const pid_t pid = spawn({kElbowd, "--simulate", "--speed", "10", "--raw-log", raw, "--no-realtime"}, dir / "out.csv",
                          dir / "err.txt");
  ASSERT_GT(pid, 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  ::kill(pid, SIGTERM);
  const int status = wait_for(pid, 30);
  ASSERT_TRUE(status >= 0 && WIFEXITED(status)) << read_file(dir / "err.txt");
  EXPECT_EQ(WEXITSTATUS(status), 0) << read_file(dir / "err.txt");
  const std::string log = read_file(raw);
  const std::size_t rows = data_rows(log);
  EXPECT_GT(rows, 100u);
  EXPECT_EQ(rows, data_rows(read_file(dir / "out.csv")));  // every output row has its raw row
  ASSERT_FALSE(log.empty());
  EXPECT_EQ(log.back(), '\n');  // the last row is complete
}

TEST(FirmwareE2E, SigkillLosesAtMostTheLastSecond) {
  for (int trial = 0; trial < 2; ++trial) {
    TempDir dir;
    const std::string raw = dir / "raw.csv";
    // Real time, so that "one second" is the wall-clock second a kill can cost.
    const pid_t pid = spawn({kElbowd, "--simulate", "--speed", "1", "--raw-log", raw, "--no-realtime"},
                            dir / "out.csv", dir / "err.txt");
    ASSERT_GT(pid, 0);
    std::this_thread::sleep_for(std::chrono::milliseconds(2600 + 300 * trial));
    ::kill(pid, SIGKILL);
    wait_for(pid, 10);
    const std::size_t out_rows = data_rows(read_file(dir / "out.csv"));
    const std::size_t raw_rows = data_rows(read_file(raw));
    EXPECT_GT(out_rows, 150u) << read_file(dir / "err.txt");
    EXPECT_GE(raw_rows + 100, out_rows) << "more than 1 s (100 rows) lost";
    // What is in the file is readable up to the last complete line.
    std::string error;
    auto reader = recording::RecordingReader::open(raw, error);
    ASSERT_TRUE(reader) << error;
  }
}

TEST(FirmwareE2E, Sigusr1ReZeroes) {
  TempDir dir;
  const pid_t pid = spawn({kElbowd, "--simulate", "--speed", "10", "--stdout", "none", "--no-realtime"},
                          dir / "out.txt", dir / "err.txt");
  ASSERT_GT(pid, 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(800));
  ::kill(pid, SIGUSR1);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  ::kill(pid, SIGINT);
  const int status = wait_for(pid, 30);
  ASSERT_TRUE(status >= 0 && WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
  const std::string err = read_file(dir / "err.txt");
  EXPECT_NE(err.find("SIGUSR1: re-zero requested"), std::string::npos) << err;
  EXPECT_NE(err.find("re-zeros 1"), std::string::npos) << err;
}

// A re-zero (SIGUSR1, the button, POST /rezero) is in the raw log's rezero column, so a replay
// reproduces the run past it. The still pose after the start is where a re-zero shows: the request
// comes while the simulated arm rests (3 s), after the first zero; the new zero is then taken from
// the rest after the request, so ignoring the marker gives other angles.
TEST(FirmwareE2E, AReZeroIsInTheRawLogAndTheReplayReproducesIt) {
  ASSERT_TRUE(exists(kElbowd)) << kElbowd;
  TempDir dir;
  const std::string raw = dir / "raw.csv";
  const std::string live = dir / "live.csv";
  const pid_t pid = spawn({kElbowd, "--simulate", "--duration", "12", "--speed", "1", "--full-precision", "--raw-log",
                           raw, "--no-realtime"},
                          live, dir / "err.txt");
  ASSERT_GT(pid, 0);
  // The first zero needs 0.5 s of rest; the rest lasts 3 s of simulated (here: real) time. Wait for
  // the first output row (elbowd ticking, its signals handled; under an emulator start-up is slow),
  // then about 1 s more.
  for (int i = 0; i < 1000 && lines_of(read_file(live)).size() < 2; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  ::kill(pid, SIGUSR1);
  const int status = wait_for(pid, 60);
  ASSERT_TRUE(status >= 0 && WIFEXITED(status));
  ASSERT_EQ(WEXITSTATUS(status), 0) << read_file(dir / "err.txt");
  const std::string err = read_file(dir / "err.txt");
  ASSERT_NE(err.find("elbowd: re-zero applied at t = "), std::string::npos) << err;

  // Exactly one raw-log row carries the marker.
  std::string error;
  auto reader = recording::RecordingReader::open(raw, error);
  ASSERT_TRUE(reader) << error;
  recording::RecordingRow row;
  int marked = 0;
  double marked_t_s = 0.0;
  while (reader->next(row) == recording::ReadStatus::row) {
    if (row.rezero) {
      ++marked;
      marked_t_s = row.sample.t_s;
    }
  }
  ASSERT_TRUE(reader->layout().has_rezero);
  ASSERT_EQ(marked, 1);

  const std::vector<std::string> live_lines = lines_of(read_file(live));
  const std::vector<std::string> mine = lines_of(replay_in_process(raw, ArmSide::right));
  ASSERT_EQ(mine.size(), live_lines.size());
  for (std::size_t i = 0; i < mine.size(); ++i) ASSERT_EQ(mine[i], live_lines[i]) << "row " << i;
  if (marked_t_s > 0.05 && marked_t_s < 2.4) {  // the request fell in the rest: the new zero changes the angles
    EXPECT_NE(lines_of(replay_in_process(raw, ArmSide::right, false)), live_lines)
        << "the re-zero at t = " << marked_t_s << " s had no effect";
  }
  if (exists(kReplay)) {
    const std::string replayed = dir / "replayed.csv";
    ASSERT_EQ(run({kReplay, raw, "-o", replayed}, dir / "replay.out", dir / "replay.err"), 0)
        << read_file(dir / "replay.err");
    expect_replay_matches(live_lines, lines_of(read_file(replayed)), "re-zero");
    EXPECT_NE(read_file(dir / "replay.err").find("re-zeros:         1"), std::string::npos)
        << read_file(dir / "replay.err");
  }
}

// A stalled stream leaves a gap in the raw log's t; elbowd's tracker goes on across it. The replay of
// an elbowd raw log must do the same (a gap in any other recording restarts the tracker), or a log
// from a loaded device would not replay to the device's output.
TEST(FirmwareE2E, AGapInTheRawLogIsReplayedAsTheDeviceWentOn) {
  if (!exists(kReplay)) GTEST_SKIP() << "elbow-replay not built (" << kReplay << ")";
  TempDir dir;
  const std::string raw = dir / "raw.csv";
  ASSERT_EQ(run({kElbowd, "--simulate", "--duration", "12", "--speed", "20", "--stdout", "none", "--raw-log", raw,
                 "--no-realtime"},
                dir / "o", dir / "e"),
            0)
      << read_file(dir / "e");
  // 150 rows (1.5 s, more where the loaded board lost ticks) cut out of the middle: the device stalled.
  std::vector<std::string> lines = lines_of(read_file(raw));
  std::size_t header = 0;
  while (header < lines.size() && lines[header].rfind("t,", 0) != 0) ++header;
  ASSERT_LT(header + 400, lines.size()) << read_file(dir / "e");
  const std::size_t cut = header + (lines.size() - header) / 2;
  lines.erase(lines.begin() + static_cast<std::ptrdiff_t>(cut), lines.begin() + static_cast<std::ptrdiff_t>(cut + 150));
  const std::string gapped = dir / "gapped.csv";
  {
    std::ofstream f(gapped);
    for (const std::string& l : lines) f << l << '\n';
  }
  const std::vector<std::string> device = lines_of(replay_in_process(gapped, ArmSide::right));
  const std::string replayed = dir / "replayed.csv";
  ASSERT_EQ(run({kReplay, gapped, "-o", replayed}, dir / "r.out", dir / "r.err"), 0) << read_file(dir / "r.err");
  expect_replay_matches(device, lines_of(read_file(replayed)), "gapped raw log");
  EXPECT_NE(read_file(dir / "r.err").find("an elbowd raw log: the tracker went on across them"), std::string::npos)
      << read_file(dir / "r.err");
  // Without elbowd's comment line the same rows restart the tracker at the gap: other output.
  std::vector<std::string> plain;
  for (std::size_t i = header; i < lines.size(); ++i) plain.push_back(lines[i]);
  const std::string anonymous = dir / "anonymous.csv";
  {
    std::ofstream f(anonymous);
    for (const std::string& l : plain) f << l << '\n';
  }
  const std::string restarted = dir / "restarted.csv";
  ASSERT_EQ(run({kReplay, anonymous, "-o", restarted}, dir / "r2.out", dir / "r2.err"), 0) << read_file(dir / "r2.err");
  EXPECT_NE(read_file(dir / "r2.err").find("the tracker started afresh after each"), std::string::npos)
      << read_file(dir / "r2.err");
  EXPECT_NE(read_file(restarted), read_file(replayed));
}

TEST(FirmwareE2E, RawLogNeverOverwrites) {
  TempDir dir;
  const std::string raw = dir / "raw.csv";
  { std::ofstream(raw) << "precious\n"; }
  const int rc = run({kElbowd, "--simulate", "--duration", "1", "--speed", "10", "--raw-log", raw, "--no-realtime"},
                     dir / "out.txt", dir / "err.txt");
  EXPECT_EQ(rc, 1);
  EXPECT_EQ(read_file(raw), "precious\n");
  EXPECT_NE(read_file(dir / "err.txt").find(raw), std::string::npos);
}

TEST(FirmwareE2E, CheckConfigExitCodes) {
  TempDir dir;
  EXPECT_EQ(run({kElbowd, "--check-config", std::string(ELBOWCAL_SOURCE_DIR) + "/firmware/deploy/elbowd.toml"},
                dir / "o", dir / "e"),
            0)
      << read_file(dir / "e");
  { std::ofstream(dir / "bad.toml") << "[bus]\ntype = \"i2c\"\nspeed = 1\n"; }
  EXPECT_EQ(run({kElbowd, "--check-config", dir / "bad.toml"}, dir / "o", dir / "e"), 1);
  EXPECT_NE(read_file(dir / "e").find("bad.toml:3:1: unknown key 'speed' in [bus]"), std::string::npos)
      << read_file(dir / "e");
  EXPECT_EQ(run({kElbowd, "--bogus"}, dir / "o", dir / "e"), 2);
  // A directory is no config (it used to be "valid" and run on the defaults).
  EXPECT_EQ(run({kElbowd, "--check-config", dir.path}, dir / "o", dir / "e"), 1);
  EXPECT_NE(read_file(dir / "e").find("is a directory, not a config file"), std::string::npos) << read_file(dir / "e");
  EXPECT_EQ(run({kElbowd, "--config", dir.path, "--simulate", "--duration", "1"}, dir / "o", dir / "e"), 1);
  EXPECT_NE(read_file(dir / "e").find("is a directory"), std::string::npos) << read_file(dir / "e");
  // A forgotten value: the next option is not taken as the value.
  EXPECT_EQ(run({kElbowd, "--simulate", "--raw-log", "--udp", "127.0.0.1:9"}, dir / "o", dir / "e"), 2);
  EXPECT_NE(read_file(dir / "e").find("--raw-log needs a path (the next argument, '--udp', is an option"),
            std::string::npos)
      << read_file(dir / "e");
  EXPECT_FALSE(exists(dir.path + "/--udp"));
  // A malformed --udp address gets an address error (a quote in it used to give a TOML syntax error).
  EXPECT_EQ(run({kElbowd, "--simulate", "--udp", "1.2.3\"x:99"}, dir / "o", dir / "e"), 2);
  EXPECT_NE(read_file(dir / "e").find("--udp: \"1.2.3\"x\" is not an IPv4 address"), std::string::npos)
      << read_file(dir / "e");
  EXPECT_EQ(read_file(dir / "e").find("TOML syntax error"), std::string::npos) << read_file(dir / "e");
}

}  // namespace

namespace {

TEST(FirmwareE2E, AutomaticLogNamesNeverCollide) {
  // Three instances started in the same second all choose the same free name; O_EXCL lets one create
  // it, and the other two take the next free suffixes instead of exiting with "already exists".
  TempDir dir;
  { std::ofstream(dir / "logs.toml") << "[output]\nraw_log_dir = \"" << dir.path << "\"\nstdout = \"none\"\n"; }
  // Start just after a second boundary, so that all three name their log in the same second.
  const auto now = std::chrono::system_clock::now().time_since_epoch();
  const auto into_second = now - std::chrono::duration_cast<std::chrono::seconds>(now);
  std::this_thread::sleep_for(std::chrono::milliseconds(1050) - into_second);
  std::vector<pid_t> pids;
  const std::string outs[3] = {dir / "o0", dir / "o1", dir / "o2"};
  const std::string errs[3] = {dir / "e0", dir / "e1", dir / "e2"};
  for (int k = 0; k < 3; ++k) {
    pids.push_back(spawn({kElbowd, "--simulate", "--duration", "1", "--config", dir / "logs.toml"}, outs[k], errs[k]));
  }
  for (int k = 0; k < 3; ++k) {
    const int status = wait_for(pids[k], 60.0 * test::slowdown());
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << read_file(errs[k]);
  }
  int logs = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir.path)) {
    const std::string name = e.path().filename().string();
    logs += name.rfind("elbowd-", 0) == 0 && name.size() > 4 && name.compare(name.size() - 4, 4, ".csv") == 0;
  }
  EXPECT_EQ(logs, 3);
}

TEST(FirmwareE2E, ARawLogWriteFailureIsReportedWhenItHappens) {
  // A file-size limit (EFBIG, as a full disk gives ENOSPC) mid-run: said at once, with the rows that
  // reached the file, the run ends with exit 1, and the summary counts the rows on disk.
  TempDir dir;
  const std::string log = dir / "raw.csv";
  std::string cmd = "ulimit -f 400; exec ";
  cmd += test::emulator_prefix();
  cmd += test::shell_quote(kElbowd);
  cmd += " --simulate --duration 20 --speed 20 --stdout none --raw-log ";
  cmd += test::shell_quote(log);
  EXPECT_EQ(run({"/bin/sh", "-c", cmd}, dir / "o", dir / "e"), 1) << read_file(dir / "e");
  const std::string err = read_file(dir / "e");
  std::string expected = "elbowd: raw log: ";  // appended (GCC 12 -O3: false -Wrestrict on "x" + string)
  expected += log;
  expected += ": write failed after";
  const auto said = err.find(expected);
  ASSERT_NE(said, std::string::npos) << err;
  EXPECT_NE(err.find("the rest of this run is not logged", said), std::string::npos) << err;
  // Said when it happened: before the end-of-run summary.
  const auto summary = err.find("elbowd: summary");
  ASSERT_NE(summary, std::string::npos) << err;
  EXPECT_LT(said, summary) << err;
  EXPECT_NE(err.find("rows written to it (of"), std::string::npos) << err;
}

// Every datagram to the limited broadcast address fails (EACCES: no SO_BROADCAST). The error is said
// when it first happens, then at most every 10 s, and the summary counts them all.
TEST(FirmwareE2E, UdpSendErrorsAreSaidAtOnceRateLimitedAndCounted) {
  TempDir dir;
  const int rc = run({kElbowd, "--simulate", "--duration", "20", "--speed", "20", "--stdout", "none", "--no-realtime",
                      "--udp", "255.255.255.255:9870"},
                     dir / "o", dir / "e");
  const std::string err = read_file(dir / "e");
  EXPECT_EQ(rc, 0) << err;
  const auto said = err.find("elbowd: udp 255.255.255.255:9870: send failed (");  // EACCES here
  ASSERT_NE(said, std::string::npos) << err;
  ASSERT_NE(err.find("); 1 errors so far, reported at most every 10 s", said), std::string::npos) << err;
  // About 1 s of real time: one report only.
  EXPECT_EQ(err.find("send failed", err.find('\n', said)), std::string::npos) << err;
  const auto summary = err.find("elbowd: summary");
  ASSERT_NE(summary, std::string::npos) << err;
  EXPECT_LT(said, summary) << err;
  const std::string count_line = "elbowd: udp 255.255.255.255:9870: 0 datagrams sent, ";
  const auto counted = err.find(count_line);
  ASSERT_NE(counted, std::string::npos) << err;
  EXPECT_GT(std::strtoull(err.c_str() + counted + count_line.size(), nullptr, 10), 1000u) << err;
}

TEST(FirmwareE2E, WobblingSimulatedSensorsEngageTheSoftTissueLowPass) {
  // --sim-soft-tissue-deg: the simulated sensors wobble on their segments; the tracker's window low-pass
  // engages and the exit summary says so. Rigid (the default): no such line.
  for (const char* deg : {"0.5", "0"}) {
    TempDir dir;
    const int rc = run({kElbowd, "--simulate", "--duration", "15", "--speed", "15", "--stdout", "none",
                        "--no-realtime", "--no-raw-log", "--sim-soft-tissue-deg", deg},
                       dir / "o", dir / "e");
    const std::string err = read_file(dir / "e");
    ASSERT_EQ(rc, 0) << err;
    ASSERT_NE(err.find("elbowd: summary"), std::string::npos) << err;
    const bool said = err.find("elbowd: soft tissue: the sensors wobble on their segments (") != std::string::npos;
    EXPECT_EQ(said, std::string(deg) != "0") << deg << "\n" << err;
  }
  for (const std::vector<std::string>& bad :
       {std::vector<std::string>{kElbowd, "--simulate", "--duration", "1", "--sim-soft-tissue-deg", "11"},
        std::vector<std::string>{kElbowd, "--simulate", "--duration", "1", "--sim-soft-tissue-deg", "lots"},
        std::vector<std::string>{kElbowd, "--duration", "1", "--sim-soft-tissue-deg", "1"}}) {
    TempDir dir;
    EXPECT_EQ(run(bad, dir / "o", dir / "e"), 2) << bad.back();
    EXPECT_NE(read_file(dir / "e").find("--sim-soft-tissue-deg"), std::string::npos) << read_file(dir / "e");
  }
}

TEST(FirmwareE2E, CheckMountingReportsARotatedSimulatedMagnetometer) {
  TempDir dir;
  { std::ofstream(dir / "9d.toml") << "[imu.upper]\nmag_enabled = true\n[imu.fore]\nmag_enabled = true\n"; }
  const std::vector<std::string> args = {kElbowd, "--simulate", "--check-mounting", "--duration", "40",
                                         "--sim-mag-mount", "y,-x,z", "--config", dir / "9d.toml"};
  EXPECT_EQ(run(args, dir / "o", dir / "e"), 1) << read_file(dir / "e");
  const std::string report = read_file(dir / "o");
  EXPECT_NE(report.find("fore: magnetometer vs gyro: DISAGREES"), std::string::npos) << report;
  EXPECT_NE(report.find("set imu.fore.mag_mount = \"y,-x,z\""), std::string::npos) << report;
  {
    std::ofstream(dir / "9d-mounted.toml") << "[imu.upper]\nmag_enabled = true\nmag_mount = \"y,-x,z\"\n"
                                              "[imu.fore]\nmag_enabled = true\nmag_mount = \"y,-x,z\"\n";
  }
  std::vector<std::string> fixed = args;
  fixed.back() = dir / "9d-mounted.toml";
  EXPECT_EQ(run(fixed, dir / "o", dir / "e"), 0) << read_file(dir / "o") << read_file(dir / "e");
  EXPECT_NE(read_file(dir / "o").find("all chips agree with their gyro"), std::string::npos) << read_file(dir / "o");
  EXPECT_EQ(run({kElbowd, "--sim-mag-mount", "x,y,-z", "--simulate"}, dir / "o", dir / "e"), 2);
  EXPECT_NE(read_file(dir / "e").find("is a reflection"), std::string::npos) << read_file(dir / "e");
}

TEST(FirmwareE2E, MissingBusIsAClearErrorNotACrash) {
  // The shipped config on a host without the Pi's I2C bus: elbowd must name the device and exit 1.
  if (exists("/dev/i2c-1")) GTEST_SKIP() << "/dev/i2c-1 exists: this host has real hardware";
  TempDir dir;
  const int rc = run({kElbowd, "--config", std::string(ELBOWCAL_SOURCE_DIR) + "/firmware/deploy/elbowd.toml",
                      "--duration", "1", "--no-raw-log", "--no-realtime"},
                     dir / "out.txt", dir / "err.txt", 30);
  EXPECT_EQ(rc, 1);
  const std::string err = read_file(dir / "err.txt");
  EXPECT_NE(err.find("/dev/i2c-1"), std::string::npos) << err;
  EXPECT_NE(err.find("upper"), std::string::npos) << err;
}

}  // namespace

namespace {

TEST(FirmwareE2E, UdpDatagramsMirrorTheJsonStream) {
  const int sock = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  ASSERT_GE(sock, 0);
  int rcvbuf = 4 << 20;
  ::setsockopt(sock, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = 0;
  ASSERT_EQ(::bind(sock, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
  socklen_t len = sizeof addr;
  ASSERT_EQ(::getsockname(sock, reinterpret_cast<sockaddr*>(&addr), &len), 0);
  const std::string port = std::to_string(ntohs(addr.sin_port));

  TempDir dir;
  const int rc = run({kElbowd, "--simulate", "--duration", "3", "--speed", "5", "--stdout", "json", "--udp",
                      "127.0.0.1:" + port, "--no-realtime"},
                     dir / "out.jsonl", dir / "err.txt");
  ASSERT_EQ(rc, 0) << read_file(dir / "err.txt");
  const std::vector<std::string> json = lines_of(read_file(dir / "out.jsonl"));
  ASSERT_GT(json.size(), 100u);
  std::vector<std::string> datagrams;
  char buf[4096];
  for (;;) {
    const ssize_t n = ::recv(sock, buf, sizeof buf, MSG_DONTWAIT);
    if (n <= 0) break;
    datagrams.emplace_back(buf, static_cast<std::size_t>(n));
  }
  ::close(sock);
  ASSERT_EQ(datagrams.size(), json.size());
  for (std::size_t i = 0; i < json.size(); ++i) {
    ASSERT_EQ(json[i].front(), '{');
    ASSERT_EQ(datagrams[i], json[i] + "\n") << "row " << i;
  }
}

}  // namespace

namespace {

TEST(FirmwareE2E, RealtimeNotPermittedGivesExactlyOneWarning) {
  // Without CAP_SYS_NICE / CAP_IPC_LOCK and with the default limits, SCHED_FIFO and mlockall are not
  // permitted: elbowd must run anyway and say so in one warning line.
  std::vector<std::string> args;
  if (::geteuid() == 0) {
    if (!exists("/usr/bin/setpriv")) GTEST_SKIP() << "root and no setpriv to drop the capabilities";
    args = {"/usr/bin/setpriv", "--inh-caps=-all", "--ambient-caps=-all", "--bounding-set=-all", "--"};
  }
  TempDir dir;
  // At speed 1 (100 ticks a second): at speed 4 a loaded 2-core machine missed most ticks (35 rows).
  args.insert(args.end(), {kElbowd, "--simulate", "--duration", "2", "--speed", "1"});
  ASSERT_EQ(run(args, dir / "out.csv", dir / "err.txt"), 0) << read_file(dir / "err.txt");
  const std::string err = read_file(dir / "err.txt");
  int warnings = 0;
  for (const auto& l : lines_of(err)) warnings += l.find("warning") != std::string::npos ? 1 : 0;
  if (warnings == 0 && ::geteuid() != 0) GTEST_SKIP() << "this user is permitted real time (rtprio/memlock limits)";
  EXPECT_EQ(warnings, 1) << err;
  EXPECT_NE(err.find("SCHED_FIFO"), std::string::npos) << err;
  EXPECT_GT(data_rows(read_file(dir / "out.csv")), 100u);
}

}  // namespace
