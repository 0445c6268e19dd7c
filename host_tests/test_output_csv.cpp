// The output CSV / JSON-lines writer and the replay's accuracy helpers.
#include <gtest/gtest.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <new>
#include <random>
#include <string>

#include "elbowcal/recording/output_csv.hpp"
#include "counting_operator_new.hpp"
#include "test_portable_inputs.hpp"

namespace {

using namespace elbowcal;
using namespace elbowcal::recording;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

OutputRecord tracking_record() {
  OutputRecord r;
  r.tracker.t_s = 40.01;
  r.tracker.state = TrackerState::tracking;
  r.tracker.angles_valid = true;
  r.tracker.flexion_deg = 12.345678;
  r.tracker.pronation_deg = -45.00004;
  r.tracker.carrying_deg = -0.00001;    // rounds to zero: written without sign
  r.tracker.axes_valid = true;
  r.tracker.flexion_axis_upper = Vec3(0.6, -0.8, 0.0);
  r.tracker.pronation_axis_fore = Vec3(0.0, 0.0, -1.0);
  r.tracker.quality = 0.87654;
  r.tracker.hold = HoldReason::none;
  return r;
}

TEST(OutputCsv, HeaderNamesEveryColumnInOrder) {
  EXPECT_EQ(OutputCsvWriter::header(),
            "t,flexion_deg,pronation_deg,carrying_deg,axis1_x,axis1_y,axis1_z,axis2_x,axis2_y,axis2_z,"
            "state,quality,hold,heading_offset_deg,heading_rating,heading_source");
}

TEST(OutputCsv, FormatsATrackingRow) {
  OutputCsvWriter w(nullptr, OutputFormat::csv);
  OutputRecord r = tracking_record();
  EXPECT_EQ(w.format(r),
            "40.01,12.3457,-45.0000,0.0000,0.600000,-0.800000,0.000000,0.000000,0.000000,-1.000000,"
            "tracking,0.8765,none,,,magnetometer\n");
  r.heading_valid = true;
  r.heading_offset_deg = -3.21;
  r.heading_rating_valid = true;
  r.heading_rating = 0.5;
  EXPECT_EQ(w.format(r),
            "40.01,12.3457,-45.0000,0.0000,0.600000,-0.800000,0.000000,0.000000,0.000000,-1.000000,"
            "tracking,0.8765,none,-3.2100,0.5000,magnetometer\n");
  r.heading_rating_label = "held";
  const std::string labelled(w.format(r));
  EXPECT_TRUE(labelled.ends_with(",tracking,0.8765,none,-3.2100,held,magnetometer\n")) << labelled;
}

TEST(OutputCsv, NegativeDecimalsWriteTheShortestRoundTripForm) {
  OutputCsvWriter w(nullptr, OutputFormat::csv, OutputPrecision{-1, -1, -1});  // elbow-replay --full-precision
  OutputRecord r = tracking_record();
  r.tracker.flexion_deg = 12.345678901234567;
  r.tracker.flexion_axis_upper = Vec3(0.1 + 0.2, -0.8, 0.0);
  EXPECT_EQ(w.format(r),
            "40.01,12.345678901234567,-45.00004,-1e-05,0.30000000000000004,-0.8,0,0,0,-1,"
            "tracking,0.87654,none,,,magnetometer\n");
}

TEST(OutputCsv, CellsAreNaNOrNullWhereTheCsvIsEmpty) {
  OutputRecord r = tracking_record();
  OutputCells c = output_cells(r);
  EXPECT_EQ(c.number[0], 40.01);
  EXPECT_EQ(c.number[1], 12.345678);
  EXPECT_EQ(c.number[5], -0.8);
  EXPECT_TRUE(c.is_text[10] && std::string(c.text[10]) == "tracking");
  EXPECT_TRUE(c.is_text[12] && std::string(c.text[12]) == "none");
  EXPECT_TRUE(std::isnan(c.number[13]) && !c.is_text[13]);  // heading not valid
  EXPECT_TRUE(std::isnan(c.number[10]));                     // a text column has no number
  r.tracker.angles_valid = false;
  r.tracker.axes_valid = false;
  r.hold_valid = false;
  r.tracker.quality = kNaN;
  c = output_cells(r);
  for (int i : {1, 2, 3, 4, 5, 6, 7, 8, 9, 11}) EXPECT_TRUE(std::isnan(c.number[static_cast<std::size_t>(i)])) << i;
  EXPECT_TRUE(c.is_text[12] && c.text[12] == nullptr);
  r.heading_rating_label = "held";
  c = output_cells(r);
  EXPECT_TRUE(c.is_text[14] && std::string(c.text[14]) == "held");
}

TEST(OutputCsv, InvalidFieldsAreEmpty) {
  OutputCsvWriter w(nullptr, OutputFormat::csv);
  OutputRecord r;
  r.tracker.t_s = 1.5;
  r.tracker.state = TrackerState::calibrating;
  r.tracker.angles_valid = false;
  r.tracker.flexion_deg = 10.0;  // must not be printed
  r.tracker.axes_valid = true;
  r.tracker.flexion_axis_upper = Vec3(1, 0, 0);
  r.tracker.pronation_axis_fore = Vec3(0, 1, 0);
  r.tracker.hold = HoldReason::low_excitation;
  EXPECT_EQ(w.format(r), "1.5,,,,1.000000,0.000000,0.000000,0.000000,1.000000,0.000000,calibrating,0.0000,"
                         "low_excitation,,,magnetometer\n");
  r.tracker.axes_valid = false;
  r.t_valid = false;
  r.hold_valid = false;
  EXPECT_EQ(w.format(r), ",,,,,,,,,,calibrating,0.0000,,,,magnetometer\n");
}

TEST(OutputCsv, NeverPrintsNanOrInf) {
  OutputCsvWriter csv(nullptr, OutputFormat::csv);
  OutputCsvWriter json(nullptr, OutputFormat::json_lines);
  OutputRecord r = tracking_record();
  r.tracker.t_s = kNaN;
  r.tracker.flexion_deg = kNaN;
  r.tracker.pronation_deg = kInf;
  r.tracker.carrying_deg = -kInf;
  r.tracker.flexion_axis_upper = Vec3(kNaN, 0, 1);
  r.tracker.quality = kNaN;
  r.heading_valid = true;
  r.heading_offset_deg = kInf;
  r.heading_rating_valid = true;
  r.heading_rating = kNaN;
  EXPECT_EQ(csv.format(r), ",,,,,0.000000,1.000000,0.000000,0.000000,-1.000000,tracking,,none,,,magnetometer\n");
  const std::string line(json.format(r));
  EXPECT_EQ(line.find("nan"), std::string::npos) << line;
  EXPECT_EQ(line.find("inf"), std::string::npos) << line;
  EXPECT_EQ(line,
            "{\"t\":null,\"flexion_deg\":null,\"pronation_deg\":null,\"carrying_deg\":null,"
            "\"axis1_x\":null,\"axis1_y\":0.000000,\"axis1_z\":1.000000,\"axis2_x\":0.000000,"
            "\"axis2_y\":0.000000,\"axis2_z\":-1.000000,\"state\":\"tracking\",\"quality\":null,"
            "\"hold\":\"none\",\"heading_offset_deg\":null,\"heading_rating\":null,"
            "\"heading_source\":\"magnetometer\"}\n");
}

TEST(OutputCsv, JsonLinesUseNullForEmpty) {
  OutputCsvWriter w(nullptr, OutputFormat::json_lines);
  OutputRecord r;
  r.tracker.t_s = 0.25;
  EXPECT_EQ(w.format(r),
            "{\"t\":0.25,\"flexion_deg\":null,\"pronation_deg\":null,\"carrying_deg\":null,"
            "\"axis1_x\":null,\"axis1_y\":null,\"axis1_z\":null,\"axis2_x\":null,\"axis2_y\":null,"
            "\"axis2_z\":null,\"state\":\"zeroing\",\"quality\":0.0000,\"hold\":\"none\","
            "\"heading_offset_deg\":null,\"heading_rating\":null,\"heading_source\":\"magnetometer\"}\n");
}

TEST(OutputCsv, TimeIsWrittenSoItReadsBackExactly) {
  OutputCsvWriter w(nullptr, OutputFormat::csv);
  for (const unsigned seed : {1u, 2u, 3u}) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> t_dist(0.0, 1e6);
    for (int i = 0; i < 2000; ++i) {
      OutputRecord r;
      r.tracker.t_s = i % 3 == 0 ? t_dist(rng) : std::round(t_dist(rng) * 100.0) / 100.0;
      const std::string line(w.format(r));
      const std::string t_text = line.substr(0, line.find(','));
      double back = 0.0;
      const auto res = std::from_chars(t_text.data(), t_text.data() + t_text.size(), back);
      ASSERT_EQ(res.ec, std::errc()) << t_text;
      ASSERT_EQ(back, r.tracker.t_s) << t_text;
    }
  }
  OutputRecord r;
  r.tracker.t_s = 40.01;
  EXPECT_EQ(std::string(w.format(r)).substr(0, 6), "40.01,");
}

TEST(OutputCsv, FixedFormattingRoundsAndDropsNegativeZero) {
  std::string s;
  EXPECT_TRUE(append_fixed(s, -0.00004, 4));
  EXPECT_EQ(s, "0.0000");
  s.clear();
  EXPECT_TRUE(append_fixed(s, -0.0, 4));
  EXPECT_EQ(s, "0.0000");
  s.clear();
  EXPECT_TRUE(append_fixed(s, -0.00006, 4));
  EXPECT_EQ(s, "-0.0001");
  s.clear();
  EXPECT_TRUE(append_fixed(s, 179.99996, 4));
  EXPECT_EQ(s, "180.0000");
  s.clear();
  EXPECT_TRUE(append_fixed(s, 1e300, 6));  // too long for fixed: shortest form instead
  EXPECT_EQ(s, "1e+300");
  s.clear();
  EXPECT_FALSE(append_fixed(s, kNaN, 4));
  EXPECT_FALSE(append_shortest(s, -kInf));
  EXPECT_TRUE(s.empty());
}

TEST(OutputCsv, IdenticalRecordsGiveIdenticalBytesInFiles) {
  auto write_file = [](std::FILE* f, unsigned seed) {
    OutputCsvWriter w(f, OutputFormat::csv);
    EXPECT_TRUE(w.write_header());
    std::mt19937 rng(seed);
    test::Normal d(0.0, 50.0);
    for (int i = 0; i < 500; ++i) {
      OutputRecord r;
      r.tracker.t_s = 0.01 * i;
      r.tracker.angles_valid = i % 4 != 0;
      r.tracker.flexion_deg = d(rng);
      r.tracker.pronation_deg = d(rng);
      r.tracker.carrying_deg = d(rng);
      r.tracker.axes_valid = i % 7 != 0;
      r.tracker.flexion_axis_upper = elbowcal::test::draw3(d, rng).normalized();
      r.tracker.pronation_axis_fore = elbowcal::test::draw3(d, rng).normalized();
      r.tracker.quality = std::abs(d(rng)) / 200.0;
      r.tracker.state = static_cast<TrackerState>(i % 3);
      r.tracker.hold = static_cast<HoldReason>(i % 7);
      EXPECT_TRUE(w.write(r));
    }
    EXPECT_TRUE(w.finish());
    EXPECT_EQ(w.rows_written(), 500u);
  };
  for (const unsigned seed : {5u, 6u, 7u}) {
    char* buf_a = nullptr;
    std::size_t len_a = 0;
    char* buf_b = nullptr;
    std::size_t len_b = 0;
    std::FILE* a = open_memstream(&buf_a, &len_a);
    std::FILE* b = open_memstream(&buf_b, &len_b);
    ASSERT_TRUE(a && b);
    write_file(a, seed);
    write_file(b, seed);
    std::fclose(a);
    std::fclose(b);
    const std::string text_a(buf_a, len_a);
    const std::string text_b(buf_b, len_b);
    std::free(buf_a);
    std::free(buf_b);
    EXPECT_EQ(text_a, text_b);
    std::size_t lines = 0;
    for (const char c : text_a) lines += c == '\n';
    EXPECT_EQ(lines, 501u);
    EXPECT_EQ(text_a.find("nan"), std::string::npos);
    // Every line has 16 fields.
    std::size_t start = 0;
    while (start < text_a.size()) {
      const std::size_t end = text_a.find('\n', start);
      const std::string line = text_a.substr(start, end - start);
      EXPECT_EQ(std::count(line.begin(), line.end(), ','), 15) << line;
      start = end + 1;
    }
  }
}

TEST(OutputCsv, FormattingDoesNotAllocate) {
  OutputCsvWriter csv(nullptr, OutputFormat::csv);
  OutputCsvWriter json(nullptr, OutputFormat::json_lines);
  OutputRecord r = tracking_record();
  std::size_t bytes = 0;
  const elbowcal::test::AllocationCounter allocations;  // formatting a row must not allocate
  for (int i = 0; i < 1000; ++i) {
    // Worst-case widths: huge and tiny values, every field present.
    r.tracker.t_s = i % 2 ? 1.7976931348623157e308 : 4.9406564584124654e-324;
    r.tracker.flexion_deg = i % 3 ? -1.2345678901234567e300 : -9.87654321e15;
    r.tracker.pronation_deg = -1e63;
    r.tracker.carrying_deg = -9.999999999999999e62;
    r.tracker.flexion_axis_upper = Vec3(-1e60, -2.2250738585072014e-308, -0.123456789);
    r.tracker.quality = -1e62;
    r.heading_valid = true;
    r.heading_offset_deg = -1e61;
    r.heading_rating_valid = true;
    r.heading_rating = -1e59;
    r.tracker.hold = HoldReason::degenerate_axes;
    bytes += csv.format(r).size() + json.format(r).size();
  }
  EXPECT_EQ(allocations.count(), 0u);
  EXPECT_GT(bytes, 0u);
}

TEST(OutputCsv, WriteReportsFailure) {
  std::FILE* f = std::fopen("/dev/full", "w");
  if (!f) GTEST_SKIP() << "/dev/full not available";
  std::setvbuf(f, nullptr, _IONBF, 0);
  OutputCsvWriter w(f, OutputFormat::csv);
  EXPECT_FALSE(w.write_header());
  EXPECT_FALSE(w.finish());
  std::fclose(f);
}

TEST(Accuracy, AxisErrorIsSignInvariantAndExact) {
  for (const unsigned seed : {1u, 2u, 3u, 4u}) {
    std::mt19937 rng(seed);
    test::Normal d(0.0, 1.0);
    std::uniform_real_distribution<double> angle(0.0, 90.0);
    for (int i = 0; i < 200; ++i) {
      const Vec3 truth = elbowcal::test::draw3(d, rng).normalized();
      const Vec3 perp = truth.cross(elbowcal::test::draw3(d, rng)).normalized();
      const double a_deg = angle(rng);
      const Vec3 est = test::portable_cos(a_deg * kRadPerDeg) * truth + test::portable_sin(a_deg * kRadPerDeg) * perp;
      EXPECT_NEAR(axis_error_deg(est, truth), a_deg, 1e-6);
      EXPECT_NEAR(axis_error_deg(-est, truth), a_deg, 1e-6);
      EXPECT_NEAR(axis_error_deg(3.0 * est, -0.5 * truth), a_deg, 1e-6);
    }
  }
  EXPECT_EQ(axis_error_deg(Vec3(1, 0, 0), Vec3(1, 0, 0)), 0.0);
  EXPECT_EQ(axis_error_deg(Vec3::Zero(), Vec3(1, 0, 0)), 90.0);
  EXPECT_EQ(axis_error_deg(Vec3(kNaN, 0, 0), Vec3(1, 0, 0)), 90.0);
}

TEST(Accuracy, WrapDeg) {
  EXPECT_EQ(wrap_deg(0.0), 0.0);
  EXPECT_EQ(wrap_deg(190.0), -170.0);
  EXPECT_EQ(wrap_deg(-190.0), 170.0);
  EXPECT_EQ(wrap_deg(720.5), 0.5);
  EXPECT_EQ(wrap_deg(180.0), -180.0);
  EXPECT_EQ(wrap_deg(-180.0), -180.0);
}

TEST(Accuracy, ErrorStats) {
  ErrorStats s;
  EXPECT_EQ(s.rmse_deg(), 0.0);
  s.add(3.0);
  s.add(-4.0);
  s.add(kNaN);  // ignored
  EXPECT_EQ(s.count(), 2u);
  EXPECT_DOUBLE_EQ(s.rmse_deg(), std::sqrt(12.5));
  EXPECT_EQ(s.max_abs_deg(), 4.0);
}

TEST(Accuracy, AxisConvergenceFindsTheLastUnbrokenRun) {
  AxisConvergence c(2.0);
  EXPECT_FALSE(c.within_now());
  c.add(0.0, false, 0.0, 0.0);  // no axes: outside
  c.add(1.0, true, 1.0, 1.0);
  c.add(2.0, true, 1.9, 2.0);
  EXPECT_TRUE(c.within_now());
  EXPECT_EQ(c.since_t_s(), 1.0);
  c.add(3.0, true, 1.0, 2.1);   // one axis out: run broken
  EXPECT_FALSE(c.within_now());
  c.add(4.0, true, 0.5, 0.5);
  c.add(5.0, true, 0.5, 0.5);
  EXPECT_TRUE(c.within_now());
  EXPECT_EQ(c.since_t_s(), 4.0);
  c.add(6.0, true, kNaN, 0.5);  // NaN error counts as outside
  EXPECT_FALSE(c.within_now());
  EXPECT_EQ(c.rows(), 7u);
}

}  // namespace
