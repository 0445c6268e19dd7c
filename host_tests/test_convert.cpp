// The conversion library of elbow-convert (tools/convert): field splitting, the SampleTimeFine unwrap,
// the Movella DOT and generic readers on files in the vendor's layout, and the pairing/resampling.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "elbowcal/convert/generic_csv.hpp"
#include "elbowcal/convert/movella_dot.hpp"
#include "elbowcal/convert/pairing.hpp"
#include "elbowcal/convert/text_table.hpp"
#include "elbowcal/recording/unit_options.hpp"
#include "test_dir.hpp"

namespace {

namespace fs = std::filesystem;
using namespace elbowcal;
using namespace elbowcal::convert;

const std::string kDotDir = ELBOWCAL_SOURCE_DIR "/host_tests/data/dot/";

class ConvertFiles : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = elbowcal::test::make_test_dir("elbowcal_convert_");
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string file(const std::string& name, const std::string& text) {
    const fs::path p = dir_ / name;
    std::ofstream(p, std::ios::binary) << text;
    return p.string();
  }
  fs::path dir_;
};

/// The head of a Movella DOT SDK export (docs/convert.md), then `rows`.
std::string dot_text(const std::string& rows, const std::string& columns =
                                                  "PacketCounter,SampleTimeFine,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z") {
  const std::string pad(17, ',');
  std::string s = "sep=,\n";
  s += "DeviceTag:,7";
  s += pad;
  s += "\n";
  s += "SyncStatus:,Synced";
  s += pad;
  s += "\n";
  s += "OutputRate:,60Hz";
  s += pad;
  s += "\n";
  s += "Measurement Mode:,Rate quantities";
  s += pad;
  s += "\n";
  s += "Movella Technologies B. V. 2005-2023,,";
  s += pad;
  s += "\n\n";
  s += columns + "\n";
  s += rows;
  return s;
}

ImuSeries linear_series(const std::string& name, double t0, double rate_hz, int n, double slope) {
  ImuSeries s;
  s.file = name;
  s.time_column = "t";
  s.has_mag = true;
  for (int i = 0; i < n; ++i) {
    SeriesSample x;
    x.t_s = t0 + i / rate_hz;
    x.gyr_rad_s = Vec3(slope * x.t_s, 1.0 - x.t_s, 2.0 * slope * x.t_s);
    x.acc_m_s2 = Vec3(9.0 + x.t_s, -x.t_s, 0.5 * x.t_s);
    x.mag = Vec3(x.t_s, 1.0, -x.t_s);
    x.line = static_cast<uint64_t>(i + 2);
    s.samples.push_back(x);
  }
  return s;
}

TEST(ConvertText, SplitsTrimsAndUnquotes) {
  EXPECT_EQ(split_fields("1, 2268972329, 0.5, ", ','), (std::vector<std::string>{"1", "2268972329", "0.5", ""}));
  EXPECT_EQ(split_fields("\"Time (s)\";\"a;b\" ; x", ';'), (std::vector<std::string>{"Time (s)", "a;b", "x"}));
  EXPECT_EQ(split_fields("\"say \"\"hi\"\"\",b", ','), (std::vector<std::string>{"say \"hi\"", "b"}));
  EXPECT_EQ(split_fields("", ','), (std::vector<std::string>{""}));
}

TEST(ConvertText, NumbersAreStrict) {
  EXPECT_EQ(parse_number(" 8.217787835747004E-4 "), 8.217787835747004E-4);
  EXPECT_EQ(parse_number("+2"), 2.0);
  for (const char* bad : {"", "1.5s", "0x10", "nan", "inf", "1e999", "1,5", "--1"}) {
    EXPECT_FALSE(parse_number(bad).has_value()) << bad;
  }
}

TEST(ConvertDot, UnwrapsTheThirtyTwoBitCounter) {
  uint64_t epoch = 0;
  bool wrapped = false;
  EXPECT_TRUE(unwrap_sample_time_fine(100, 16767, epoch, wrapped));
  EXPECT_FALSE(wrapped);
  EXPECT_TRUE(unwrap_sample_time_fine(kSampleTimeFineRange_us - 10000, 6666, epoch, wrapped));
  EXPECT_TRUE(wrapped);
  EXPECT_EQ(epoch, kSampleTimeFineRange_us);
  EXPECT_FALSE(unwrap_sample_time_fine(50000, 40000, epoch, wrapped));  // backwards, no wrap
  EXPECT_FALSE(unwrap_sample_time_fine(50000, 50000, epoch, wrapped));  // repeated
  EXPECT_EQ(epoch, kSampleTimeFineRange_us);
}

TEST(ConvertDot, ReadsTheSdkExportWithItsUnitsAndWrap) {
  DotFile f;
  std::string error;
  std::vector<std::string> warnings;
  ASSERT_TRUE(read_dot(kDotDir + "upper_rate_quantities_mag.csv", {}, f, error, warnings)) << error;
  EXPECT_TRUE(warnings.empty());
  EXPECT_EQ(f.device_tag, "1");
  EXPECT_EQ(f.sync_status, "Synced");
  EXPECT_EQ(f.output_rate, "60Hz");
  EXPECT_EQ(f.measurement_mode, "Rate quantities (with mag)");
  ASSERT_EQ(f.series.samples.size(), 240u);
  EXPECT_TRUE(f.series.has_mag);
  EXPECT_EQ(f.first_sample_time_fine_us, 4292467296u);
  EXPECT_EQ(f.wraps, 1u);
  // Line 13 is the first row: "1, 4292467296, 0.0, 0.0, 9.806650161743164, 0.10000000149011612, ...".
  const SeriesSample& s0 = f.series.samples[0];
  EXPECT_EQ(s0.line, 13u);
  EXPECT_EQ(s0.t_s, 0.0);
  EXPECT_EQ(s0.acc_m_s2.z(), 9.806650161743164);
  EXPECT_NEAR(s0.gyr_rad_s.x(), 0.10000000149011612 * M_PI / 180.0, 1e-15);
  EXPECT_EQ(s0.mag.x(), 0.3499999940395355);
  // Strictly increasing across the wrap, at 60 Hz.
  for (std::size_t i = 1; i < f.series.samples.size(); ++i) {
    const double dt = f.series.samples[i].t_s - f.series.samples[i - 1].t_s;
    ASSERT_NEAR(dt, 1.0 / 60.0, 2e-6) << "row " << i;
  }
  EXPECT_NEAR(f.series.samples.back().t_s, 239.0 / 60.0, 1e-6);
}

TEST(ConvertDot, ReadsTheAppRecordingExportWithTrailingCommas) {
  DotFile f;
  std::string error;
  std::vector<std::string> warnings;
  ASSERT_TRUE(read_dot(kDotDir + "fore_recording_export.csv", {}, f, error, warnings)) << error;
  EXPECT_EQ(f.series.samples.size(), 240u);
  EXPECT_FALSE(f.series.has_mag);
  EXPECT_TRUE(f.sync_status.empty());
  EXPECT_EQ(f.series.samples[1].acc_m_s2.y(), -2.3269785742741078E-4);
}

TEST_F(ConvertFiles, DotErrorsNameFileLineAndColumn) {
  struct Case {
    std::string text;
    std::string message;  ///< after the path
  };
  const std::vector<Case> cases = {
      {dot_text("1, 1000, 0, 0, 9.8, 1, 2, 3\n2, 17666, 0, 0, 9.8, 1, abc, 3\n"),
       ":10:7 (Gyr_Y): not a finite number: \"abc\""},
      {dot_text("1, 1000, 0, 0, 9.8, 1, 2, 3\n2, 900, 0, 0, 9.8, 1, 2, 3\n"),
       ":10:2 (SampleTimeFine): time goes backwards: 900 after 1000 (line 9)"},
      {dot_text("1, 1000, 0, 0, 9.8, 1, 2, 3\n2, 1000, 0, 0, 9.8, 1, 2, 3\n"),
       ":10:2 (SampleTimeFine): repeated time: 1000 after 1000 (line 9); a sample exported twice?"},
      {dot_text("1, 1000, 0, 0, 9.8, 1, 2, 3\n2, 17666, 0, 0, 9.8\n"),
       ":10:6 (Gyr_X): truncated line: expected at least 8 fields, got 5"},
      {dot_text("1, -5, 0, 0, 9.8, 1, 2, 3\n"),
       ":9:2 (SampleTimeFine): not a SampleTimeFine (an unsigned 32-bit count of microseconds): \"-5\""},
      {dot_text("1, 4294967296, 0, 0, 9.8, 1, 2, 3\n"),
       ":9:2 (SampleTimeFine): not a SampleTimeFine (an unsigned 32-bit count of microseconds): \"4294967296\""},
      {dot_text(""), ":8: no data rows after the column row"},
      {dot_text("1, 1000, 1, 2, 3\n", "PacketCounter,SampleTimeFine,Euler_X,Euler_Y,Euler_Z"),
       ":8: no Acc_X, Acc_Y, Acc_Z, Gyr_X, Gyr_Y, Gyr_Z columns"},
      {"t,gyr1_x\n0,1\n", ": no column row naming SampleTimeFine"},
  };
  for (const Case& c : cases) {
    const std::string path = file("dot.csv", c.text);
    DotFile f;
    std::string error;
    std::vector<std::string> warnings;
    EXPECT_FALSE(read_dot(path, {}, f, error, warnings)) << c.message;
    EXPECT_EQ(error.rfind(path + c.message, 0), 0u) << error << "\nexpected: " << c.message;
  }
  DotFile f;
  std::string error;
  std::vector<std::string> warnings;
  EXPECT_FALSE(read_dot((dir_ / "absent.csv").string(), {}, f, error, warnings));
  EXPECT_NE(error.find("absent.csv: cannot open: "), std::string::npos) << error;
}

TEST_F(ConvertFiles, DotCutLastLineIsAWarning) {
  const std::string path = file("cut.csv", dot_text("1, 1000, 0, 0, 9.8, 1, 2, 3\n2, 17666, 0, 0, 9"));
  DotFile f;
  std::string error;
  std::vector<std::string> warnings;
  ASSERT_TRUE(read_dot(path, {}, f, error, warnings)) << error;
  EXPECT_EQ(f.series.samples.size(), 1u);
  EXPECT_TRUE(f.last_line_cut);
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_EQ(warnings[0], path + ":10: the last line is cut mid-row (no line end): left out");
}

TEST(ConvertDot, PutsTheSecondFileOnTheFirstsClockAcrossAWrap) {
  DotFile a, b;
  SeriesSample s;
  a.series.samples.push_back(s);
  b.series.samples.push_back(s);
  a.first_sample_time_fine_us = kSampleTimeFineRange_us - 1000;  // just before the wrap
  b.first_sample_time_fine_us = 3000;                            // 4000 us later, after it
  EXPECT_EQ(put_on_clock_of(a, b), 4000);
  EXPECT_DOUBLE_EQ(b.series.samples[0].t_s, 0.004);
  DotFile c;
  c.series.samples.push_back(s);
  c.first_sample_time_fine_us = kSampleTimeFineRange_us - 500;  // and the other way round
  std::swap(a.first_sample_time_fine_us, b.first_sample_time_fine_us);
  a.first_sample_time_fine_us = 3000;
  EXPECT_EQ(put_on_clock_of(a, c), -3500);
}

TEST_F(ConvertFiles, GenericOneFileWithUnitsAndDelimiter) {
  const std::string path = file("g.csv",
                                "# exported by a logger\n"
                                "time_ms;ax;ay;az;gx;gy;gz;bx;by;bz;cx;cy;cz\n"
                                "1000;0;0;1;90;0;0;0;0;-1;0;180;0\n"
                                "1010;0;0.5;1;90;0;0;0;0;-1;0;180;0\n");
  SensorColumns upper, fore;
  upper.acc = {"ax", "ay", "az"};
  upper.gyr = {"gx", "gy", "gz"};
  fore.acc = {"bx", "by", "bz"};
  fore.gyr = {"cx", "cy", "cz"};
  GenericOptions o;
  o.delimiter = ';';
  std::string error;
  std::vector<std::string> warnings;
  const std::string ms("ms"), deg("deg/s"), g("g");
  ASSERT_TRUE(recording::apply_unit_option("--time-unit", &ms, o.units, error));
  ASSERT_TRUE(recording::apply_unit_option("--gyro-unit", &deg, o.units, error));
  ASSERT_TRUE(recording::apply_unit_option("--acc-unit", &g, o.units, error));
  std::vector<ImuSeries> out;
  ASSERT_TRUE(read_generic(path, "time_ms", {upper, fore}, o, out, error, warnings)) << error;
  ASSERT_EQ(out.size(), 2u);
  ASSERT_EQ(out[0].samples.size(), 2u);
  EXPECT_DOUBLE_EQ(out[0].samples[1].t_s, 1.01);
  EXPECT_DOUBLE_EQ(out[0].samples[0].gyr_rad_s.x(), M_PI / 2);
  EXPECT_DOUBLE_EQ(out[0].samples[1].acc_m_s2.y(), 0.5 * 9.80665);
  EXPECT_DOUBLE_EQ(out[1].samples[0].acc_m_s2.z(), -9.80665);
  EXPECT_DOUBLE_EQ(out[1].samples[0].gyr_rad_s.y(), M_PI);
  EXPECT_EQ(out[1].samples[1].line, 4u);
}

TEST_F(ConvertFiles, GenericErrorsNameFileLineAndColumn) {
  SensorColumns s;
  s.acc = {"ax", "ay", "az"};
  s.gyr = {"gx", "gy", "gz"};
  const std::string header = "t,ax,ay,az,gx,gy,gz\n";
  struct Case {
    std::string text;
    std::string message;
  };
  const std::vector<Case> cases = {
      {header + "0,0,0,1,0,0,0\n0.01,0,x,1,0,0,0\n", ":3:3 (ay): not a finite number: \"x\""},
      {header + "0,0,0,1,0,0,0\n0.01,0,,1,0,0,0\n", ":3:3 (ay): empty cell"},
      {header + "0,0,0,1,0,0,0\n0,0,0,1,0,0,0\n", ":3:1 (t): repeated time: \"0\" after \"0\" (line 2)"},
      {header + "1,0,0,1,0,0,0\n0.5,0,0,1,0,0,0\n", ":3:1 (t): time goes backwards: \"0.5\" after \"1\" (line 2)"},
      {header + "0,0,0,1\n", ":2:5 (gx): truncated line: expected at least 7 fields, got 4"},
      {"t,ax,ay,az,gx,gy\n0,0,0,1,0,0\n", ":1: no column \"gz\" in the header (it has: t, ax, ay, az, gx, gy)"},
      {"t;ax;ay;az;gx;gy;gz\n", ":1: no column \"t\", \"gx\", \"gy\", \"gz\", \"ax\", \"ay\", \"az\" in the header (it has: t;ax;ay;az;gx;gy;gz); is the delimiter another one (--delimiter)?"},
      {header, ":1: no data rows after the header"},
      {"# only a comment\n", ": no header line"},
  };
  for (const Case& c : cases) {
    const std::string path = file("g.csv", c.text);
    std::vector<ImuSeries> out;
    std::string error;
    std::vector<std::string> warnings;
    EXPECT_FALSE(read_generic(path, "t", {s}, {}, out, error, warnings)) << c.message;
    EXPECT_EQ(error.rfind(path + c.message, 0), 0u) << error << "\nexpected: " << c.message;
  }
}

TEST(ConvertUnits, TheSharedOptionParser) {
  recording::InputUnits u;
  std::string error;
  const std::string bad("furlongs"), us("us");
  EXPECT_TRUE(recording::is_unit_option("--acc-unit"));
  EXPECT_FALSE(recording::is_unit_option("--unit"));
  EXPECT_FALSE(recording::apply_unit_option("--gyro-unit", &bad, u, error));
  EXPECT_EQ(error, "--gyro-unit must be rad/s or deg/s, not \"furlongs\"");
  EXPECT_FALSE(u.gyro_given);
  EXPECT_FALSE(recording::apply_unit_option("--time-unit", nullptr, u, error));
  EXPECT_EQ(error, "--time-unit must be s, ms or us, not \"\"");
  EXPECT_TRUE(recording::apply_unit_option("--time-unit", &us, u, error));
  EXPECT_TRUE(u.time_given);
  EXPECT_EQ(u.time, recording::TimeUnit::us);
}

TEST(ConvertResample, InterpolationIsExactOnLinearSignalsAndRefusesGaps) {
  const ImuSeries s = linear_series("s.csv", 10.0, 100.0, 101, 3.0);
  std::size_t cursor = 0;
  ImuSample v;
  bool on_sample = false;
  // Between samples: a linear signal comes out exact (to rounding).
  for (const double t : {10.0033, 10.505, 10.987, 10.0051}) {  // the last goes back in time
    ASSERT_TRUE(interpolate(s, t, 1.0, cursor, v, &on_sample)) << t;
    EXPECT_FALSE(on_sample);
    EXPECT_NEAR(v.gyr_rad_s.x(), 3.0 * t, 1e-12);
    EXPECT_NEAR(v.acc_m_s2.x(), 9.0 + t, 1e-12);
    EXPECT_NEAR(v.mag.z(), -t, 1e-12);
  }
  // On a sample: its values exactly.
  ASSERT_TRUE(interpolate(s, s.samples[40].t_s, 1.0, cursor, v, &on_sample));
  EXPECT_TRUE(on_sample);
  EXPECT_EQ(v.gyr_rad_s, s.samples[40].gyr_rad_s);
  // Outside, or across a step longer than allowed: no value.
  EXPECT_FALSE(interpolate(s, 9.999, 1.0, cursor, v));
  EXPECT_FALSE(interpolate(s, 11.0001, 1.0, cursor, v));
  EXPECT_FALSE(interpolate(s, 10.005, 0.005, cursor, v));
}

TEST(ConvertResample, ErrorOnASineStaysWithinTheLinearInterpolationBound) {
  // Source 60 Hz, a 2 Hz sine of amplitude 1: linear interpolation errs by at most h^2/8 max|f''|.
  const double f_hz = 2.0, h = 1.0 / 60.0;
  ImuSeries s;
  s.file = "sine";
  for (int i = 0; i < 600; ++i) {
    SeriesSample x;
    x.t_s = i * h;
    x.gyr_rad_s = Vec3(std::sin(2 * M_PI * f_hz * x.t_s), 0, 0);
    s.samples.push_back(x);
  }
  const double bound = h * h / 8.0 * std::pow(2 * M_PI * f_hz, 2);
  std::size_t cursor = 0;
  double worst = 0.0;
  for (int k = 0; k < 999; ++k) {
    const double t = 0.0001 + k * 0.01;  // a 100 Hz grid, off the source samples
    ImuSample v;
    ASSERT_TRUE(interpolate(s, t, 1.0, cursor, v));
    worst = std::max(worst, std::fabs(v.gyr_rad_s.x() - std::sin(2 * M_PI * f_hz * t)));
  }
  EXPECT_LE(worst, bound);
  EXPECT_GT(worst, 0.5 * bound);  // the bound is tight: the check measures something
}

TEST(ConvertPairing, MismatchedRatesAreResampledOntoTheUpperWithAWarning) {
  const ImuSeries upper = linear_series("upper.csv", 5.0, 60.0, 300, 2.0);  // 5 .. 9.983 s
  const ImuSeries fore = linear_series("fore.csv", 5.5, 90.0, 400, 2.0);    // 5.5 .. 9.933 s
  PairingResult r;
  std::string error;
  ASSERT_TRUE(pair_series(upper, fore, {}, r, error)) << error;
  EXPECT_TRUE(r.resampled);
  EXPECT_NEAR(r.upper_rate_hz, 60.0, 1e-6);
  EXPECT_NEAR(r.fore_rate_hz, 90.0, 1e-6);
  EXPECT_NEAR(r.span_start_s, 5.5, 1e-12);
  EXPECT_NEAR(r.span_end_s, 5.5 + 399.0 / 90.0, 1e-12);
  ASSERT_FALSE(r.warnings.empty());
  EXPECT_EQ(r.warnings[0].rfind("the sample rates differ: upper.csv 60.000 Hz, fore.csv 90.000 Hz", 0), 0u)
      << r.warnings[0];
  // Rows: the upper's samples inside the common span, t from 0; the forearm interpolated (exact here).
  std::size_t inside = 0;
  for (const SeriesSample& u : upper.samples) inside += u.t_s >= r.span_start_s - 1e-9 && u.t_s <= r.span_end_s + 1e-9;
  EXPECT_EQ(inside, 267u);
  ASSERT_EQ(r.rows.size(), inside);
  EXPECT_EQ(r.rows[0].t_s, 0.0);
  EXPECT_NEAR(r.t0_s, 5.5, 1e-12);
  for (const PairedSample& p : r.rows) {
    const double t = p.t_s + r.t0_s;
    ASSERT_NEAR(p.upper.gyr_rad_s.x(), 2.0 * t, 1e-12);
    ASSERT_NEAR(p.fore.gyr_rad_s.x(), 2.0 * t, 1e-9);
    ASSERT_NEAR(p.fore.acc_m_s2.y(), -t, 1e-9);
    ASSERT_TRUE(p.fore.has_mag);
  }
  EXPECT_NE(r.notes[0].find(": left out upper.csv first 0.500 s, last 0.050 s"), std::string::npos) << r.notes[0];
  EXPECT_EQ(r.notes[0].find("fore.csv first"), std::string::npos) << r.notes[0];  // nothing of it left out
}

TEST(ConvertPairing, UniformGridAndGapsAreLeftAsGaps) {
  ImuSeries upper = linear_series("upper.csv", 0.0, 100.0, 1000, 1.0);
  ImuSeries fore = linear_series("fore.csv", 0.0, 100.0, 1000, 1.0);
  // A 2 s hole in the forearm (a gap), and one dropped upper sample (bridged on the grid).
  fore.samples.erase(fore.samples.begin() + 300, fore.samples.begin() + 500);
  upper.samples.erase(upper.samples.begin() + 700);
  PairingOptions o;
  o.rate_hz = 50.0;
  PairingResult r;
  std::string error;
  ASSERT_TRUE(pair_series(upper, fore, o, r, error)) << error;
  // 0 .. 9.99 s at 50 Hz is 500 grid times; those strictly inside the gap (2.99, 5.0) are left out.
  EXPECT_EQ(r.rows.size() + r.rows_in_gaps, 500u);
  EXPECT_EQ(r.rows_in_gaps, 100u);
  for (std::size_t i = 1; i < r.rows.size(); ++i) {
    const double dt = r.rows[i].t_s - r.rows[i - 1].t_s;
    ASSERT_TRUE(std::fabs(dt - 0.02) < 1e-9 || dt > 2.0) << i;
  }
  bool gap_warned = false, dropped_warned = false;
  for (const std::string& w : r.warnings) {
    gap_warned = gap_warned || w.rfind("fore.csv:502: a gap of 2.010 s in time", 0) == 0;
    dropped_warned = dropped_warned || w.rfind("upper.csv: 1 place with missing samples", 0) == 0;
  }
  EXPECT_TRUE(gap_warned);
  EXPECT_TRUE(dropped_warned);
}

TEST(ConvertPairing, NoCommonTimeIsAnErrorAndAlignStartFixesIt) {
  const ImuSeries upper = linear_series("upper.csv", 0.0, 100.0, 100, 1.0);
  const ImuSeries fore = linear_series("fore.csv", 100.0, 100.0, 100, 1.0);
  PairingResult r;
  std::string error;
  EXPECT_FALSE(pair_series(upper, fore, {}, r, error));
  EXPECT_EQ(error.rfind("no common time: upper.csv covers 0.000000 .. 0.990000 s and fore.csv covers 100.000000", 0), 0u)
      << error;
  PairingOptions o;
  o.align_start = true;
  ASSERT_TRUE(pair_series(upper, fore, o, r, error)) << error;
  EXPECT_EQ(r.rows.size(), 100u);
  EXPECT_FALSE(r.resampled);
}

}  // namespace
