// Tests of the recording CSV writer: never overwrites, round-trips every double bit-exactly, writes the
// documented header, reports missing data and output errors.
#include <fcntl.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "elbowcal/recording/recording_reader.hpp"
#include "elbowcal/recording/recording_writer.hpp"
#include "elbowcal/sim/arm_simulator.hpp"

namespace {

using namespace elbowcal;
using namespace elbowcal::recording;
namespace fs = std::filesystem;

class RecordingWriterTest : public ::testing::Test {
 protected:
  void SetUp() override {
    char tmpl[] = "/tmp/elbowcal_writer_XXXXXX";
    ASSERT_NE(mkdtemp(tmpl), nullptr);
    dir_ = tmpl;
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string path(const std::string& name) const { return (dir_ / name).string(); }
  static std::string slurp(const std::string& p) {
    std::ifstream in(p, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }
  fs::path dir_;
};

std::vector<std::string> split(const std::string& line, char sep) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : line) {
    if (c == sep) {
      out.push_back(cur);
      cur.clear();
    } else {
      cur += c;
    }
  }
  out.push_back(cur);
  return out;
}

std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> lines = split(text, '\n');
  if (!lines.empty() && lines.back().empty()) lines.pop_back();
  return lines;
}

PairedSample random_sample(std::mt19937_64& rng, double t) {
  // Doubles with random bits over a wide exponent range, to exercise every digit count.
  std::uniform_real_distribution<double> mant(-1.0, 1.0);
  std::uniform_int_distribution<int> expo(-320, 300);
  auto value = [&] {  // sequenced (argument order is unspecified): the exponent first, as on x86-64
    const int e = expo(rng) / 10;
    const double m = mant(rng);
    return std::ldexp(m, e);
  };
  PairedSample s;
  s.t_s = t;
  for (ImuSample* imu : {&s.upper, &s.fore}) {
    imu->gyr_rad_s = Vec3(value(), value(), value());
    imu->acc_m_s2 = Vec3(value(), value(), value());
    imu->mag = Vec3(value(), value(), value());
    imu->has_mag = true;
  }
  return s;
}

TEST_F(RecordingWriterTest, NeverOverwritesAnExistingFile) {
  const std::string p = path("precious.csv");
  { std::ofstream(p) << "precious data\n"; }
  RecordingWriter w;
  std::string error;
  EXPECT_FALSE(w.open(p, RecordingColumns{}, error));
  EXPECT_NE(error.find(p), std::string::npos) << error;
  EXPECT_NE(error.find("exists"), std::string::npos) << error;
  EXPECT_FALSE(w.is_open());
  EXPECT_EQ(slurp(p), "precious data\n");

  // Also not through a symlink, dangling or not.
  const std::string link = path("link.csv");
  fs::create_symlink(path("nowhere.csv"), link);
  EXPECT_FALSE(w.open(link, RecordingColumns{}, error));
  EXPECT_FALSE(fs::exists(path("nowhere.csv")));
}

TEST_F(RecordingWriterTest, ErrorNamesPathWhenDirectoryIsMissing) {
  const std::string p = path("no/such/dir/out.csv");
  RecordingWriter w;
  std::string error;
  EXPECT_FALSE(w.open(p, RecordingColumns{}, error));
  EXPECT_NE(error.find(p), std::string::npos) << error;
  EXPECT_FALSE(w.open("", RecordingColumns{}, error));
  EXPECT_FALSE(error.empty());
}

TEST_F(RecordingWriterTest, RoundTripsEveryDoubleBitExactly) {
  for (uint64_t seed : {1ULL, 2ULL, 3ULL}) {
    const std::string p = path("rt" + std::to_string(seed) + ".csv");
    RecordingColumns cols;
    cols.mag_upper = cols.mag_fore = cols.truth_angles = cols.truth_axes = true;
    cols.flexion_axis_true = Vec3(0.1, -0.2, 0.97).normalized();
    cols.pronation_axis_true = Vec3(-0.3, 0.9, 0.1).normalized();
    RecordingWriter w;
    std::string error;
    ASSERT_TRUE(w.open(p, cols, error)) << error;
    std::mt19937_64 rng(seed);
    std::vector<PairedSample> samples;
    std::vector<TruthAngles> truths;
    for (int i = 0; i < 3000; ++i) {  // > 64 KiB: the buffer drains mid-stream
      samples.push_back(random_sample(rng, i * 0.01 + 1e-3 / 3.0));
      truths.push_back({std::ldexp(0.123456789, i % 40 - 20), -1.0 / (i + 3.0)});
      ASSERT_TRUE(w.write(samples.back(), truths.back(), error)) << error;
    }
    // Extremes.
    PairedSample extreme = samples.back();
    extreme.t_s = 1e9 + 0.5;
    extreme.upper.gyr_rad_s = Vec3(std::numeric_limits<double>::denorm_min(), std::numeric_limits<double>::max(),
                                   -std::numeric_limits<double>::min());
    extreme.fore.acc_m_s2 = Vec3(-0.0, 0.1 + 0.2, 1.0 / 3.0);
    samples.push_back(extreme);
    truths.push_back({0.0, 0.0});
    ASSERT_TRUE(w.write(extreme, truths.back(), error)) << error;
    EXPECT_EQ(w.rows_written(), samples.size());
    ASSERT_TRUE(w.close(error)) << error;

    const std::vector<std::string> lines = lines_of(slurp(p));
    ASSERT_EQ(lines.size(), samples.size() + 1);
    EXPECT_EQ(lines[0], recording_header(cols));
    const std::vector<std::string> header = split(lines[0], ',');
    ASSERT_EQ(header.size(), 1u + 6u * 3u + 2u + 6u);
    for (std::size_t r = 0; r < samples.size(); ++r) {
      const std::vector<std::string> f = split(lines[r + 1], ',');
      ASSERT_EQ(f.size(), header.size()) << "row " << r;
      std::vector<double> expected = {samples[r].t_s};
      for (const Vec3* v : {&samples[r].upper.gyr_rad_s, &samples[r].upper.acc_m_s2, &samples[r].fore.gyr_rad_s,
                            &samples[r].fore.acc_m_s2, &samples[r].upper.mag, &samples[r].fore.mag}) {
        expected.insert(expected.end(), {v->x(), v->y(), v->z()});
      }
      expected.push_back(truths[r].flexion_deg);
      expected.push_back(truths[r].pronation_deg);
      for (const Vec3* v : {&cols.flexion_axis_true, &cols.pronation_axis_true}) {
        expected.insert(expected.end(), {v->x(), v->y(), v->z()});
      }
      for (std::size_t c = 0; c < f.size(); ++c) {
        const double parsed = std::strtod(f[c].c_str(), nullptr);
        ASSERT_EQ(std::memcmp(&parsed, &expected[c], sizeof(double)), 0)
            << "row " << r << " column " << header[c] << ": '" << f[c] << "'";
        ASSERT_LE(f[c].size(), 24u);
      }
    }
  }
}

TEST_F(RecordingWriterTest, HeaderFollowsColumnGroupsAndComments) {
  const std::string p = path("h.csv");
  RecordingColumns cols;
  cols.comments = {"seed=7 side=left", "rate_hz=100"};
  RecordingWriter w;
  std::string error;
  ASSERT_TRUE(w.open(p, cols, error)) << error;
  PairedSample s;
  s.t_s = 0.25;
  ASSERT_TRUE(w.write(s, std::nullopt, error)) << error;
  ASSERT_TRUE(w.close(error));
  const std::vector<std::string> lines = lines_of(slurp(p));
  ASSERT_EQ(lines.size(), 4u);
  EXPECT_EQ(lines[0], "# seed=7 side=left");
  EXPECT_EQ(lines[1], "# rate_hz=100");
  EXPECT_EQ(lines[2], "t,gyr1_x,gyr1_y,gyr1_z,acc1_x,acc1_y,acc1_z,gyr2_x,gyr2_y,gyr2_z,acc2_x,acc2_y,acc2_z");
  EXPECT_EQ(lines[3], "0.25,0,0,0,0,0,0,0,0,0,0,0,0");

  RecordingColumns mag_only;
  mag_only.mag_fore = true;
  const std::string h = recording_header(mag_only);
  EXPECT_NE(h.find(",mag2_x,mag2_y,mag2_z"), std::string::npos);
  EXPECT_EQ(h.find("mag1"), std::string::npos);
  EXPECT_EQ(h.find("true"), std::string::npos);

  // The rezero column (elbowd's raw log): 1 on the row of a re-zero, and it reads back.
  RecordingColumns with_rezero;
  with_rezero.rezero = true;
  EXPECT_EQ(recording_header(with_rezero).substr(recording_header(with_rezero).size() - 7), ",rezero");
  {
    const std::string pr = path("rezero.csv");
    RecordingWriter wr;
    ASSERT_TRUE(wr.open(pr, with_rezero, error)) << error;
    s.t_s = 0.0;
    ASSERT_TRUE(wr.write(s, std::nullopt, error, false)) << error;
    s.t_s = 0.01;
    ASSERT_TRUE(wr.write(s, std::nullopt, error, true)) << error;
    ASSERT_TRUE(wr.close(error));
    const std::vector<std::string> rl = lines_of(slurp(pr));
    ASSERT_EQ(rl.size(), 3u);
    EXPECT_EQ(rl[1], "0,0,0,0,0,0,0,0,0,0,0,0,0,0");
    EXPECT_EQ(rl[2], "0.01,0,0,0,0,0,0,0,0,0,0,0,0,1");
    auto reader = RecordingReader::open(pr, error);
    ASSERT_TRUE(reader) << error;
    RecordingRow row;
    ASSERT_EQ(reader->next(row), ReadStatus::row);
    EXPECT_FALSE(row.rezero);
    ASSERT_EQ(reader->next(row), ReadStatus::row);
    EXPECT_TRUE(row.rezero);
  }

  RecordingColumns bad;
  bad.comments = {"two\nlines"};
  EXPECT_FALSE(w.open(path("bad.csv"), bad, error));
  EXPECT_NE(error.find("line break"), std::string::npos);
  EXPECT_FALSE(fs::exists(path("bad.csv")));
}

TEST_F(RecordingWriterTest, MissingGroupDataIsAnError) {
  RecordingColumns cols;
  cols.mag_upper = true;
  cols.truth_angles = true;
  RecordingWriter w;
  std::string error;
  ASSERT_TRUE(w.open(path("m.csv"), cols, error)) << error;
  PairedSample s;
  s.upper.has_mag = false;
  EXPECT_FALSE(w.write(s, TruthAngles{}, error));
  EXPECT_NE(error.find("magnetometer"), std::string::npos) << error;
  EXPECT_NE(error.find("row 1"), std::string::npos) << error;
  s.upper.has_mag = true;
  EXPECT_FALSE(w.write(s, std::nullopt, error));
  EXPECT_NE(error.find("truth"), std::string::npos) << error;
  EXPECT_TRUE(w.write(s, TruthAngles{1.0, 2.0}, error)) << error;
  EXPECT_EQ(w.rows_written(), 1u);
}

TEST_F(RecordingWriterTest, FlushMakesRowsVisible) {
  const std::string p = path("f.csv");
  RecordingWriter w;
  std::string error;
  ASSERT_TRUE(w.open(p, RecordingColumns{}, error)) << error;
  PairedSample s;
  s.t_s = 1.5;
  ASSERT_TRUE(w.write(s, std::nullopt, error));
  ASSERT_TRUE(w.flush(error)) << error;
  EXPECT_EQ(lines_of(slurp(p)).size(), 2u);
  s.t_s = 1.6;
  ASSERT_TRUE(w.write(s, std::nullopt, error));
  ASSERT_TRUE(w.sync(error)) << error;
  EXPECT_EQ(lines_of(slurp(p)).back().substr(0, 4), "1.6,");
  ASSERT_TRUE(w.close(error));
  EXPECT_TRUE(w.close(error)) << "closing twice is harmless";
  EXPECT_FALSE(w.write(s, std::nullopt, error));
}

TEST_F(RecordingWriterTest, TheBufferReachesTheFileInWholeRowsOnly) {
  // Without a flush, the file grows only when the 64 KB buffer is full: at each such moment it must
  // end on a row boundary (a SIGKILL then leaves whole rows), whatever the rows' lengths.
  const std::string p = path("whole.csv");
  RecordingWriter w;
  std::string error;
  ASSERT_TRUE(w.open(p, RecordingColumns{}, error)) << error;
  PairedSample s;
  std::uintmax_t last_size = 0;
  int drains = 0;
  for (int i = 0; i < 20000 && drains < 5; ++i) {
    s.t_s = 0.01 * i + 1e-7 * (i % 7);  // rows of varying length
    s.upper.gyr_rad_s = Vec3(0.1 * i, -1.0 / (i + 1), 3.0);
    ASSERT_TRUE(w.write(s, std::nullopt, error)) << error;
    const std::uintmax_t size = fs::file_size(p);
    if (size == last_size) continue;
    last_size = size;
    ++drains;
    const std::string text = slurp(p);
    ASSERT_EQ(text.back(), '\n') << "the file ends mid-row after drain " << drains << " (" << size << " bytes)";
  }
  EXPECT_GE(drains, 2);
  ASSERT_TRUE(w.close(error)) << error;
}

TEST_F(RecordingWriterTest, OutputErrorsAreReportedAndSticky) {
  // /dev/full accepts open() and fails every write with ENOSPC. The writer refuses to open an existing
  // path, so the test reaches it through stdout.
  const int saved = dup(STDOUT_FILENO);
  ASSERT_GE(saved, 0);
  const int full = ::open("/dev/full", O_WRONLY);
  if (full < 0) GTEST_SKIP() << "/dev/full not available";
  std::fflush(stdout);
  ASSERT_GE(dup2(full, STDOUT_FILENO), 0);
  ::close(full);
  std::string error, open_error, flush_error, write_error;
  bool opened = false, flushed = true, wrote_after = true;
  {
    RecordingWriter w;
    opened = w.open("-", RecordingColumns{}, open_error);
    PairedSample s;
    if (opened) {
      w.write(s, std::nullopt, error);
      flushed = w.flush(flush_error);
      wrote_after = w.write(s, std::nullopt, write_error);
    }
  }
  dup2(saved, STDOUT_FILENO);
  ::close(saved);
  ASSERT_TRUE(opened) << open_error;
  EXPECT_FALSE(flushed);
  EXPECT_NE(flush_error.find("<stdout>"), std::string::npos) << flush_error;
  EXPECT_NE(flush_error.find(std::strerror(ENOSPC)), std::string::npos) << flush_error;
  EXPECT_FALSE(wrote_after);
  EXPECT_EQ(write_error, flush_error);
}

// The project's reader reads what the writer wrote, bit for bit, for simulated 9D and 6D recordings.
TEST_F(RecordingWriterTest, ReaderReadsSimulatedRecordingsBitExactly) {
  for (bool mag : {true, false}) {
    sim::SimParams params;
    params.seed = mag ? 5 : 6;
    params.duration_s = 12.0;
    params.mag_enabled = mag;
    sim::ArmSimulator simulator(params);
    RecordingColumns cols;
    cols.mag_upper = cols.mag_fore = mag;
    cols.truth_angles = cols.truth_axes = true;
    cols.flexion_axis_true = simulator.flexion_axis_imu1();
    cols.pronation_axis_true = simulator.pronation_axis_imu2();
    cols.comments = {"seed=" + std::to_string(params.seed)};
    const std::string p = path(mag ? "sim9d.csv" : "sim6d.csv");
    RecordingWriter w;
    std::string error;
    ASSERT_TRUE(w.open(p, cols, error)) << error;
    std::vector<sim::SimSample> written;
    sim::SimSample s;
    while (simulator.next(s)) {
      written.push_back(s);
      ASSERT_TRUE(w.write(s.imu, TruthAngles{s.truth.flexion_true_deg, s.truth.pronation_true_deg}, error)) << error;
    }
    ASSERT_TRUE(w.close(error)) << error;

    std::unique_ptr<RecordingReader> reader = RecordingReader::open(p, error);
    ASSERT_NE(reader, nullptr) << error;
    RecordingRow row;
    std::size_t n = 0;
    auto same = [](const Vec3& a, const Vec3& b) { return std::memcmp(a.data(), b.data(), 3 * sizeof(double)) == 0; };
    while (reader->next(row) == ReadStatus::row) {
      ASSERT_LT(n, written.size());
      const sim::SimSample& ws = written[n];
      ASSERT_TRUE(row.sample_finite);
      ASSERT_EQ(std::memcmp(&row.sample.t_s, &ws.imu.t_s, sizeof(double)), 0) << "row " << n;
      ASSERT_TRUE(same(row.sample.upper.gyr_rad_s, ws.imu.upper.gyr_rad_s)) << "row " << n;
      ASSERT_TRUE(same(row.sample.upper.acc_m_s2, ws.imu.upper.acc_m_s2)) << "row " << n;
      ASSERT_TRUE(same(row.sample.fore.gyr_rad_s, ws.imu.fore.gyr_rad_s)) << "row " << n;
      ASSERT_TRUE(same(row.sample.fore.acc_m_s2, ws.imu.fore.acc_m_s2)) << "row " << n;
      ASSERT_EQ(row.sample.upper.has_mag, mag);
      ASSERT_EQ(row.sample.fore.has_mag, mag);
      if (mag) {
        ASSERT_TRUE(same(row.sample.upper.mag, ws.imu.upper.mag)) << "row " << n;
        ASSERT_TRUE(same(row.sample.fore.mag, ws.imu.fore.mag)) << "row " << n;
      }
      ASSERT_TRUE(row.has_flexion_true && row.has_pronation_true);
      ASSERT_EQ(row.flexion_true_deg, ws.truth.flexion_true_deg);
      ASSERT_EQ(row.pronation_true_deg, ws.truth.pronation_true_deg);
      ASSERT_TRUE(row.has_flexion_axis_true && row.has_pronation_axis_true);
      ASSERT_TRUE(same(row.flexion_axis_true_upper, cols.flexion_axis_true));
      ASSERT_TRUE(same(row.pronation_axis_true_fore, cols.pronation_axis_true));
      ++n;
    }
    EXPECT_TRUE(reader->error().empty()) << reader->error();
    EXPECT_EQ(n, written.size());
    EXPECT_EQ(reader->layout().has_mag_upper, mag);
    EXPECT_EQ(reader->layout().has_mag_fore, mag);
    EXPECT_EQ(reader->skipped_rows(), 0u);
  }
}

}  // namespace
