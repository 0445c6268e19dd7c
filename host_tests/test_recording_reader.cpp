// The recording CSV reader: layouts, robustness (comments, CRLF, BOM, whitespace, column order,
// unknown columns), NaN rows, every bad-input message, and the two line sources agreeing.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "elbowcal/recording/recording_reader.hpp"
#include "test_portable_inputs.hpp"

namespace {

using namespace elbowcal;
using namespace elbowcal::recording;

const std::string kHeader =
    "t,gyr1_x,gyr1_y,gyr1_z,acc1_x,acc1_y,acc1_z,gyr2_x,gyr2_y,gyr2_z,acc2_x,acc2_y,acc2_z";

struct ReadResult {
  std::vector<RecordingRow> rows;
  ReadStatus status = ReadStatus::end;
  std::string error;
  uint64_t skipped = 0;
  uint64_t first_skipped_line = 0;
  RecordingLayout layout;
};

ReadResult read_all(const std::string& text, const std::string& name = "x.csv") {
  auto reader = RecordingReader::from_memory(text, name);
  ReadResult r;
  RecordingRow row;
  for (;;) {
    r.status = reader->next(row);
    if (r.status != ReadStatus::row) break;
    r.rows.push_back(row);
  }
  r.error = reader->error();
  r.skipped = reader->skipped_rows();
  r.first_skipped_line = reader->first_skipped_line();
  r.layout = reader->layout();
  return r;
}

std::string shortest(double v) {
  char buf[64];
  const auto res = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, res.ptr);
}

/// `n` data rows with t = 0.01 * i and each value = i + column / 100.
std::string simple_rows(int n, int first_line_t_index = 0) {
  std::string s;
  for (int i = 0; i < n; ++i) {
    const int ti = first_line_t_index + i;
    s += shortest(0.01 * ti);
    for (int c = 1; c <= 12; ++c) {
      s += ',';
      s += shortest(ti + c / 100.0);
    }
    s += "\n";
  }
  return s;
}

TEST(RecordingReader, ReadsTheSharedDataHeaderLayout) {
  const std::string text = kHeader + "\n" +
                           "40,-0.0543,-0.0148,-0.0101,9.7003,1.624,-1.0824,0.0025,-0.0006,-0.0019,"
                           "9.8825,-0.1104,1.0586\n"
                           "40.01,-0.0053,-0.0169,-0.0112,9.6424,1.6049,-1.0968,-0.002,-0.0028,0.0025,"
                           "9.8916,-0.0957,1.1115\n";
  const ReadResult r = read_all(text);
  ASSERT_EQ(r.status, ReadStatus::end) << r.error;
  ASSERT_EQ(r.rows.size(), 2u);
  EXPECT_EQ(r.rows[0].line, 2u);
  EXPECT_EQ(r.rows[1].line, 3u);
  EXPECT_EQ(r.rows[0].sample.t_s, 40.0);
  EXPECT_EQ(r.rows[1].sample.t_s, 40.01);
  EXPECT_EQ(r.rows[0].sample.upper.gyr_rad_s, Vec3(-0.0543, -0.0148, -0.0101));
  EXPECT_EQ(r.rows[0].sample.upper.acc_m_s2, Vec3(9.7003, 1.624, -1.0824));
  EXPECT_EQ(r.rows[1].sample.fore.gyr_rad_s, Vec3(-0.002, -0.0028, 0.0025));
  EXPECT_EQ(r.rows[1].sample.fore.acc_m_s2, Vec3(9.8916, -0.0957, 1.1115));
  EXPECT_FALSE(r.rows[0].sample.upper.has_mag);
  EXPECT_FALSE(r.rows[0].sample.fore.has_mag);
  EXPECT_TRUE(r.rows[0].sample_finite);
  EXPECT_FALSE(r.layout.has_flexion_true);
  EXPECT_EQ(r.layout.column_count, 13u);
  EXPECT_EQ(r.layout.header_line, 1u);
  EXPECT_EQ(r.skipped, 0u);
}

// Random column order with optional and unknown columns; values must come back bit-exact.
TEST(RecordingReader, AnyColumnOrderUnknownColumnsIgnored) {
  const std::vector<std::string> known = {
      "t",      "gyr1_x", "gyr1_y", "gyr1_z", "acc1_x", "acc1_y", "acc1_z",
      "gyr2_x", "gyr2_y", "gyr2_z", "acc2_x", "acc2_y", "acc2_z", "mag1_x",
      "mag1_y", "mag1_z", "mag2_x", "mag2_y", "mag2_z", "flexion_true_deg",
      "pronation_true_deg", "flexion_axis_true_x", "flexion_axis_true_y", "flexion_axis_true_z",
      "pronation_axis_true_x", "pronation_axis_true_y", "pronation_axis_true_z"};
  for (const unsigned seed : {1u, 2u, 3u, 4u, 5u, 6u}) {
    std::mt19937 rng(seed);
    std::vector<std::string> cols = known;
    cols.push_back("temperature");
    cols.push_back("label");
    cols.push_back("");  // an unnamed column is ignored too
    std::shuffle(cols.begin(), cols.end(), rng);
    test::Normal value(0.0, 3.0);
    std::string text = "# seed " + std::to_string(seed) + "\n";
    for (std::size_t i = 0; i < cols.size(); ++i) text += (i ? "," : "") + cols[i];
    text += "\n";
    const int n = 20;
    std::vector<std::vector<double>> expect(n, std::vector<double>(known.size()));
    double t = 12.5;
    for (int r = 0; r < n; ++r) {
      t += 0.001 + std::abs(value(rng)) * 0.01;
      for (std::size_t k = 0; k < known.size(); ++k) expect[r][k] = k == 0 ? t : value(rng);
      for (std::size_t i = 0; i < cols.size(); ++i) {
        if (i) text += ",";
        const auto it = std::find(known.begin(), known.end(), cols[i]);
        if (it == known.end()) {
          text += cols[i] == "label" ? "walk ing" : shortest(value(rng));
        } else {
          text += shortest(expect[r][static_cast<std::size_t>(it - known.begin())]);
        }
      }
      text += "\n";
    }
    const ReadResult res = read_all(text);
    ASSERT_EQ(res.status, ReadStatus::end) << "seed " << seed << ": " << res.error;
    ASSERT_EQ(res.rows.size(), static_cast<std::size_t>(n));
    EXPECT_TRUE(res.layout.has_mag_upper && res.layout.has_mag_fore && res.layout.has_flexion_true &&
                res.layout.has_pronation_true && res.layout.has_flexion_axis_true &&
                res.layout.has_pronation_axis_true);
    for (int r = 0; r < n; ++r) {
      const RecordingRow& row = res.rows[r];
      const std::vector<double>& e = expect[r];
      ASSERT_TRUE(row.sample_finite);
      EXPECT_EQ(row.line, static_cast<uint64_t>(r + 3));
      EXPECT_EQ(row.sample.t_s, e[0]);
      EXPECT_EQ(row.sample.upper.gyr_rad_s, Vec3(e[1], e[2], e[3]));
      EXPECT_EQ(row.sample.upper.acc_m_s2, Vec3(e[4], e[5], e[6]));
      EXPECT_EQ(row.sample.fore.gyr_rad_s, Vec3(e[7], e[8], e[9]));
      EXPECT_EQ(row.sample.fore.acc_m_s2, Vec3(e[10], e[11], e[12]));
      EXPECT_TRUE(row.sample.upper.has_mag);
      EXPECT_TRUE(row.sample.fore.has_mag);
      EXPECT_EQ(row.sample.upper.mag, Vec3(e[13], e[14], e[15]));
      EXPECT_EQ(row.sample.fore.mag, Vec3(e[16], e[17], e[18]));
      EXPECT_TRUE(row.has_flexion_true);
      EXPECT_EQ(row.flexion_true_deg, e[19]);
      EXPECT_TRUE(row.has_pronation_true);
      EXPECT_EQ(row.pronation_true_deg, e[20]);
      EXPECT_TRUE(row.has_flexion_axis_true);
      EXPECT_EQ(row.flexion_axis_true_upper, Vec3(e[21], e[22], e[23]));
      EXPECT_TRUE(row.has_pronation_axis_true);
      EXPECT_EQ(row.pronation_axis_true_fore, Vec3(e[24], e[25], e[26]));
    }
  }
}

TEST(RecordingReader, CommentsBlankLinesCrlfBomWhitespace) {
  const std::string plain = kHeader + "\n" + simple_rows(4);
  const ReadResult ref = read_all(plain);
  ASSERT_EQ(ref.status, ReadStatus::end) << ref.error;
  ASSERT_EQ(ref.rows.size(), 4u);

  // Same data with a BOM, comments, CRLF, spaces around fields, trailing whitespace, blank lines
  // and no final newline.
  std::string messy = "\xEF\xBB\xBF# recorded by test\r\n#another: comment, with commas\r\n\r\n";
  std::string header = kHeader;
  std::replace(header.begin(), header.end(), ',', ';');
  std::string spaced;
  for (const char c : header) spaced += c == ';' ? std::string(" , ") : std::string(1, c);
  messy += spaced + " \t\r\n";
  std::string rows = simple_rows(4);
  std::size_t pos = 0;
  int k = 0;
  while ((pos = rows.find('\n', pos)) != std::string::npos) {
    const std::string ending = k == 3 ? std::string("  ") : (k == 1 ? "\t\r\n\r\n# mid-file comment\r\n" : " \r\n");
    rows.replace(pos, 1, ending);
    pos += ending.size();
    ++k;
  }
  std::string with_spaces;
  for (const char c : rows) with_spaces += c == ',' ? std::string(" ,\t") : std::string(1, c);
  messy += with_spaces;
  const ReadResult r = read_all(messy);
  ASSERT_EQ(r.status, ReadStatus::end) << r.error;
  ASSERT_EQ(r.rows.size(), 4u);
  EXPECT_EQ(r.layout.header_line, 4u);
  for (std::size_t i = 0; i < 4; ++i) {
    EXPECT_EQ(r.rows[i].sample.t_s, ref.rows[i].sample.t_s);
    EXPECT_EQ(r.rows[i].sample.upper.gyr_rad_s, ref.rows[i].sample.upper.gyr_rad_s);
    EXPECT_EQ(r.rows[i].sample.fore.acc_m_s2, ref.rows[i].sample.fore.acc_m_s2);
  }
  EXPECT_EQ(r.rows[0].line, 5u);
  EXPECT_EQ(r.rows[1].line, 6u);
  EXPECT_EQ(r.rows[2].line, 9u);  // after a blank line and a comment
  EXPECT_EQ(r.rows[3].line, 10u);
}

TEST(RecordingReader, AcceptsNumberSpellings) {
  const std::string text = kHeader + "\n" +
                           "+1.5,1e-3,-2E+2,.5,5.,0,-0,1e300,4.9e-324,7,8,9,10\n";
  const ReadResult r = read_all(text);
  ASSERT_EQ(r.status, ReadStatus::end) << r.error;
  ASSERT_EQ(r.rows.size(), 1u);
  const RecordingRow& row = r.rows[0];
  EXPECT_EQ(row.sample.t_s, 1.5);
  EXPECT_EQ(row.sample.upper.gyr_rad_s, Vec3(1e-3, -200.0, 0.5));
  EXPECT_EQ(row.sample.upper.acc_m_s2, Vec3(5.0, 0.0, 0.0));
  EXPECT_EQ(row.sample.fore.gyr_rad_s, Vec3(1e300, 4.9e-324, 7.0));
}

TEST(RecordingReader, NanRowsAreSkippedCountedAndCleared) {
  std::string text = kHeader + "\n" + simple_rows(2, 0);  // lines 2, 3
  text += "0.02,nan,0,0,0,0,9.81,0,0,0,0,0,9.81\n";         // line 4: NaN gyro
  text += simple_rows(1, 3);                                // line 5
  text += "0.04,0,0,0,0,0,9.81,0,0,0,0,-inf,9.81\n";        // line 6: -inf acc
  text += "NaN,0,0,0,0,0,9.81,0,0,0,0,0,9.81\n";            // line 7: NaN time
  text += "0.06,0,0,0,INF,0,9.81,0,0,0,0,0,9.81\n";         // line 8
  text += simple_rows(1, 7);                                // line 9
  const ReadResult r = read_all(text);
  ASSERT_EQ(r.status, ReadStatus::end) << r.error;
  ASSERT_EQ(r.rows.size(), 8u);
  EXPECT_EQ(r.skipped, 4u);
  EXPECT_EQ(r.first_skipped_line, 4u);
  const std::vector<bool> expect_finite = {true, true, false, true, false, false, false, true};
  for (std::size_t i = 0; i < r.rows.size(); ++i) {
    EXPECT_EQ(r.rows[i].sample_finite, expect_finite[i]) << "row " << i;
    // A skipped row never carries NaN into the caller.
    EXPECT_TRUE(is_finite(r.rows[i].sample.upper) && is_finite(r.rows[i].sample.fore)) << i;
    EXPECT_TRUE(std::isfinite(r.rows[i].sample.t_s));
  }
  EXPECT_TRUE(r.rows[4].t_finite);
  EXPECT_FALSE(r.rows[5].t_finite);
  EXPECT_TRUE(r.rows[6].t_finite);
  EXPECT_EQ(r.rows[6].sample.t_s, 0.06);
}

TEST(RecordingReader, NanTruthOnlyRemovesTruth) {
  const std::string text = kHeader + ",flexion_true_deg,pronation_true_deg,flexion_axis_true_x,"
                                     "flexion_axis_true_y,flexion_axis_true_z\n" +
                           "0,1,2,3,4,5,6,7,8,9,10,11,12,30.5,nan,0,0,1\n" +
                           "0.01,1,2,3,4,5,6,7,8,9,10,11,12,,-4,0,0,0\n";
  const ReadResult r = read_all(text);
  ASSERT_EQ(r.status, ReadStatus::end) << r.error;
  ASSERT_EQ(r.rows.size(), 2u);
  EXPECT_EQ(r.skipped, 0u);
  EXPECT_TRUE(r.rows[0].sample_finite);
  EXPECT_TRUE(r.rows[0].has_flexion_true);
  EXPECT_EQ(r.rows[0].flexion_true_deg, 30.5);
  EXPECT_FALSE(r.rows[0].has_pronation_true);
  EXPECT_TRUE(r.rows[0].has_flexion_axis_true);
  EXPECT_EQ(r.rows[0].flexion_axis_true_upper, Vec3(0, 0, 1));
  EXPECT_FALSE(r.rows[1].has_flexion_true);  // empty truth field
  EXPECT_TRUE(r.rows[1].has_pronation_true);
  EXPECT_EQ(r.rows[1].pronation_true_deg, -4.0);
  EXPECT_FALSE(r.rows[1].has_flexion_axis_true);  // zero vector: no axis
  EXPECT_FALSE(r.layout.has_pronation_axis_true);
}

TEST(RecordingReader, MagnetometerLayout) {
  const std::string text = kHeader + ",mag2_x,mag2_y,mag2_z\n" + "0,1,2,3,4,5,6,7,8,9,10,11,12,20,-5,40\n";
  const ReadResult r = read_all(text);
  ASSERT_EQ(r.status, ReadStatus::end) << r.error;
  ASSERT_EQ(r.rows.size(), 1u);
  EXPECT_FALSE(r.rows[0].sample.upper.has_mag);
  EXPECT_TRUE(r.rows[0].sample.fore.has_mag);
  EXPECT_EQ(r.rows[0].sample.fore.mag, Vec3(20, -5, 40));
  // NaN in a magnetometer field is a bad sample.
  const ReadResult bad = read_all(kHeader + ",mag2_x,mag2_y,mag2_z\n" + "0,1,2,3,4,5,6,7,8,9,10,11,12,20,nan,40\n");
  ASSERT_EQ(bad.status, ReadStatus::end) << bad.error;
  EXPECT_EQ(bad.skipped, 1u);
}

TEST(RecordingReader, RezeroColumnMarksTheRowsOfAReZero) {
  const std::string text = kHeader + ",rezero\n" + "0,1,2,3,4,5,6,7,8,9,10,11,12,0\n" +
                           "0.01,1,2,3,4,5,6,7,8,9,10,11,12,1\n" + "0.02,1,2,3,4,5,6,7,8,9,10,11,12,\n";
  const ReadResult r = read_all(text);
  ASSERT_EQ(r.status, ReadStatus::end) << r.error;
  EXPECT_TRUE(r.layout.has_rezero);
  ASSERT_EQ(r.rows.size(), 3u);
  EXPECT_FALSE(r.rows[0].rezero);
  EXPECT_TRUE(r.rows[1].rezero);
  EXPECT_FALSE(r.rows[2].rezero);  // empty: no re-zero
  EXPECT_TRUE(r.rows[1].sample_finite);
  EXPECT_FALSE(read_all(kHeader + "\n" + simple_rows(1)).layout.has_rezero);
  for (const char* bad : {"2", "0.5", "nan", "-1"}) {
    const ReadResult b = read_all(kHeader + ",rezero\n" + "0,1,2,3,4,5,6,7,8,9,10,11,12," + bad + "\n");
    EXPECT_EQ(b.status, ReadStatus::error) << bad;
    EXPECT_NE(b.error.find("x.csv:2:14 (rezero): rezero must be 0 or 1"), std::string::npos) << b.error;
  }
}

struct BadCase {
  const char* what;
  std::string text;
  std::string message;
};

TEST(RecordingReader, BadInputMessagesNameFileLineColumn) {
  const std::string body = simple_rows(3);  // lines 2..4
  std::string long_line(kMaxLineBytes + 1, '1');
  const std::vector<BadCase> cases = {
      {"empty file", "", "x.csv:1: empty file"},
      {"blank lines only", "\n\n  \n", "x.csv:3: no header row (only blank or comment lines)"},
      {"comments only", "# a\n# b\n# c\n", "x.csv:3: no header row (only blank or comment lines)"},
      {"header commented out", "# " + kHeader + "\n0,1,2,3,4,5,6,7,8,9,10,11,12\n",
       "x.csv:2: no header row: none of the required columns (t, gyr1_x, ...) in "
       "\"0,1,2,3,4,5,6,7,8,9,10,11,12\"; line 1 looks like a header commented out with '#'"},
      {"only a commented header", "# note\n#" + kHeader + "\n",
       "x.csv:2: no header row (only blank or comment lines); line 2 looks like a header commented out "
       "with '#'"},
      {"header missing", "0,1,2,3,4,5,6,7,8,9,10,11,12\n",
       "x.csv:1: no header row: none of the required columns (t, gyr1_x, ...) in "
       "\"0,1,2,3,4,5,6,7,8,9,10,11,12\""},
      {"missing column",
       "# c\nt,gyr1_x,gyr1_z,acc1_x,acc1_y,acc1_z,gyr2_x,gyr2_y,gyr2_z,acc2_x,acc2_y,acc2_z\n",
       "x.csv:2: missing required column gyr1_y"},
      {"missing columns", "t,gyr1_x,gyr1_y,gyr1_z,acc1_x,acc1_y,acc1_z\n",
       "x.csv:1: missing required columns gyr2_x, gyr2_y, gyr2_z, acc2_x, acc2_y, acc2_z"},
      {"duplicate column", kHeader + ",temp,gyr1_x\n" + body,
       "x.csv:1:15 (gyr1_x): duplicate column (also column 2)"},
      {"duplicate unknown column", kHeader + ",temp,temp\n",
       "x.csv:1:15 (temp): duplicate column (also column 14)"},
      {"not a number", kHeader + "\n" + body + "0.03,1,abc,3,4,5,6,7,8,9,10,11,12\n",
       "x.csv:5:3 (gyr1_y): not a number: \"abc\""},
      {"decimal comma", kHeader + "\n0,1,2,3,4,5,6,7,8,9,10,11,12,5\n",
       "x.csv:2:14: too many fields: expected 13, got 14"},
      {"hex", kHeader + "\n0,1,2,3,4,5,6,7,8,9,10,11,0x12\n",
       "x.csv:2:13 (acc2_z): not a number: \"0x12\""},
      {"two signs", kHeader + "\n+-1,1,2,3,4,5,6,7,8,9,10,11,12\n",
       "x.csv:2:1 (t): not a number: \"+-1\""},
      {"trailing garbage", kHeader + "\n0,1,2,3,4,5,6,7,8,9,10,11,12.5.1\n",
       "x.csv:2:13 (acc2_z): not a number: \"12.5.1\""},
      {"control bytes quoted", kHeader + "\n0,1,2,3,4,5,6,7,8,9,10,11,\x01\"\xff\n",
       "x.csv:2:13 (acc2_z): not a number: \"\\x01\\\"\\xff\""},
      {"long field shortened", kHeader + "\n0,1,2,3,4,5,6,7,8,9,10,11," + std::string(100, 'z') + "\n",
       "x.csv:2:13 (acc2_z): not a number: \"" + std::string(40, 'z') + "\"..."},
      {"empty field", kHeader + "\n0,1,,3,4,5,6,7,8,9,10,11,12\n", "x.csv:2:3 (gyr1_y): empty field"},
      {"out of range", kHeader + "\n0,1,2,3,4,5,6,7,8,1e999,10,11,12\n",
       "x.csv:2:10 (gyr2_z): number out of range: \"1e999\""},
      {"time backwards", kHeader + "\n" + body + "0.015,1,2,3,4,5,6,7,8,9,10,11,12\n",
       "x.csv:5:1 (t): time not strictly increasing: \"0.015\" after \"0.02\" (line 4)"},
      {"time repeated", kHeader + "\n" + body + "0.02,1,2,3,4,5,6,7,8,9,10,11,12\n",
       "x.csv:5:1 (t): time not strictly increasing: \"0.02\" after \"0.02\" (line 4)"},
      {"time backwards across a NaN row",
       kHeader + "\n" + body + "0.03,nan,2,3,4,5,6,7,8,9,10,11,12\n0.025,1,2,3,4,5,6,7,8,9,10,11,12\n",
       "x.csv:6:1 (t): time not strictly increasing: \"0.025\" after \"0.03\" (line 5)"},
      // With its line end a short row is malformed (without one it is a cut last line:
      // LastLineCutMidRowEndsTheRows).
      {"truncated line", kHeader + "\n" + body + "0.03,1,2,3,4,5,6,7,8,9,10,11\n",
       "x.csv:5:13 (acc2_z): truncated line: expected 13 fields, got 12"},
      {"truncated mid-row", kHeader + "\n" + body + "0.03,1,2,3,4\n" + simple_rows(1, 4),
       "x.csv:5:6 (acc1_y): truncated line: expected 13 fields, got 5"},
      {"too many fields", kHeader + "\n" + "0,1,2,3,4,5,6,7,8,9,10,11,12,13\n",
       "x.csv:2:14: too many fields: expected 13, got 14"},
      {"partial magnetometer", kHeader + ",mag1_x,mag1_y\n",
       "x.csv:1:14 (mag1_x): incomplete magnetometer columns for IMU1: missing mag1_z "
       "(give all three or none)"},
      {"partial magnetometer 2", "mag2_z," + kHeader + "\n",
       "x.csv:1:1 (mag2_z): incomplete magnetometer columns for IMU2: missing mag2_x, mag2_y "
       "(give all three or none)"},
      {"partial truth axis", kHeader + ",pronation_axis_true_y\n",
       "x.csv:1:14 (pronation_axis_true_y): incomplete true pronation axis columns: missing "
       "pronation_axis_true_x, pronation_axis_true_z (give all three or none)"},
      {"line too long", kHeader + "\n" + body + long_line + "\n",
       "x.csv:5: line longer than 65536 bytes"},
      {"header too long", long_line, "x.csv:1: line longer than 65536 bytes"},
  };
  for (const BadCase& c : cases) {
    const ReadResult r = read_all(c.text);
    EXPECT_EQ(r.status, ReadStatus::error) << c.what;
    EXPECT_EQ(r.error, c.message) << c.what;
    EXPECT_EQ(r.error.find('\n'), std::string::npos) << c.what;
  }
}

TEST(RecordingReader, StaysFailedAfterAnError) {
  const std::string text = kHeader + "\n0,x,2,3,4,5,6,7,8,9,10,11,12\n" + simple_rows(3, 1);
  auto reader = RecordingReader::from_memory(text);
  RecordingRow row;
  EXPECT_EQ(reader->next(row), ReadStatus::error);
  EXPECT_EQ(reader->next(row), ReadStatus::error);
  EXPECT_EQ(reader->rows(), 0u);
}

TEST(RecordingReader, HeaderOnlyHasNoRows) {
  const std::string text = kHeader + "\n";
  auto reader = RecordingReader::from_memory(text);
  RecordingRow row;
  EXPECT_EQ(reader->read_header(), ReadStatus::row);
  EXPECT_EQ(reader->next(row), ReadStatus::end);
  EXPECT_EQ(reader->next(row), ReadStatus::end);
}

TEST(RecordingReader, WideHeaderWithThousandsOfColumns) {
  // 10 000 unknown columns around the required ones (about 60 KiB of header), then a duplicate.
  std::string header = "t";
  std::string row = "0.5";
  for (int i = 0; i < 10000; ++i) {
    header += ",u" + std::to_string(i);
    row += ",x";
    if (i == 6000) {
      header += kHeader.substr(1);  // ",gyr1_x,...,acc2_z"
      row += ",1,2,3,4,5,6,7,8,9,10,11,12";
    }
  }
  ASSERT_LE(header.size(), kMaxLineBytes);
  const ReadResult r = read_all(header + "\n" + row + "\n");
  ASSERT_EQ(r.status, ReadStatus::end) << r.error;
  ASSERT_EQ(r.rows.size(), 1u);
  EXPECT_EQ(r.rows[0].sample.t_s, 0.5);
  EXPECT_EQ(r.rows[0].sample.fore.acc_m_s2, Vec3(10, 11, 12));
  const ReadResult dup = read_all(header + ",u9999\n");
  EXPECT_EQ(dup.error, "x.csv:1:10014 (u9999): duplicate column (also column 10013)");
}

TEST(RecordingReader, LineOfExactlyTheLimitIsAccepted) {
  // Pad an unknown column so the line is exactly kMaxLineBytes long.
  std::string row = "0,1,2,3,4,5,6,7,8,9,10,11,12,";
  row += std::string(kMaxLineBytes - row.size(), 'p');
  ASSERT_EQ(row.size(), kMaxLineBytes);
  const ReadResult r = read_all(kHeader + ",pad\n" + row + "\n");
  ASSERT_EQ(r.status, ReadStatus::end) << r.error;
  EXPECT_EQ(r.rows.size(), 1u);
}

std::filesystem::path temp_file(const std::string& name) {
  return std::filesystem::temp_directory_path() /
         ("elbowcal_reader_" + std::to_string(::getpid()) + "_" + name);
}

// The buffered file source splits exactly like the memory source, across buffer boundaries.
TEST(RecordingReader, FileSourceMatchesMemorySource) {
  for (const unsigned seed : {11u, 12u, 13u, 14u}) {
    std::mt19937 rng(seed);
    std::uniform_int_distribution<int> len_short(0, 200);
    std::uniform_int_distribution<int> len_long(60000, static_cast<int>(kMaxLineBytes));
    std::uniform_int_distribution<int> byte(0, 255);
    std::string data;
    for (int i = 0; i < 40; ++i) {
      const int n = (i % 7 == 3) ? len_long(rng) : len_short(rng);
      for (int k = 0; k < n; ++k) {
        char c = static_cast<char>(byte(rng));
        if (c == '\n') c = 'n';
        data += c;
      }
      if (i % 5 == 1) data += '\r';
      if (i != 39 || seed % 2) data += '\n';  // odd seeds end with a newline, even ones without
    }
    const auto path = temp_file("split_" + std::to_string(seed));
    {
      std::ofstream f(path, std::ios::binary);
      f.write(data.data(), static_cast<std::streamsize>(data.size()));
    }
    std::FILE* file = std::fopen(path.c_str(), "rb");
    ASSERT_NE(file, nullptr);
    FileLineSource from_file(file);
    MemoryLineSource from_memory(data);
    std::string a;
    std::string b;
    int lines = 0;
    for (;;) {
      const LineStatus sa = from_memory.next_line(a);
      const LineStatus sb = from_file.next_line(b);
      ASSERT_EQ(sa, sb) << "seed " << seed << " line " << lines;
      if (sa != LineStatus::ok) break;
      ASSERT_EQ(a, b) << "seed " << seed << " line " << lines;
      ++lines;
    }
    EXPECT_EQ(lines, 40) << "seed " << seed;
    std::fclose(file);
    std::filesystem::remove(path);
  }
}

TEST(RecordingReader, FileSourceStopsAtOverlongLine) {
  const auto path = temp_file("overlong");
  {
    std::ofstream f(path, std::ios::binary);
    f << "short\n" << std::string(kMaxLineBytes * 3, 'x') << "\nafter\n";
  }
  std::FILE* file = std::fopen(path.c_str(), "rb");
  ASSERT_NE(file, nullptr);
  FileLineSource source(file);
  std::string line;
  EXPECT_EQ(source.next_line(line), LineStatus::ok);
  EXPECT_EQ(line, "short");
  EXPECT_EQ(source.next_line(line), LineStatus::too_long);
  EXPECT_LE(line.capacity(), 2 * kMaxLineBytes + 64);  // bounded, not the whole line
  std::fclose(file);
  std::filesystem::remove(path);
}

TEST(RecordingReader, LastLineCutMidRowEndsTheRows) {
  const std::string body = simple_rows(3);  // lines 2..4
  for (const std::string& cut : {std::string("0.03,1,2,3,4"), std::string("0.03,1,2,3,4,5,6,7,8,9,10,11,"),
                                 std::string("0.03,1,2,-")}) {
    const std::string text = kHeader + "\n" + body + cut;  // outlives the reader
    auto reader = RecordingReader::from_memory(text, "x.csv");
    RecordingRow row;
    int rows = 0;
    ReadStatus status;
    while ((status = reader->next(row)) == ReadStatus::row) ++rows;
    EXPECT_EQ(status, ReadStatus::end) << cut << ": " << reader->error();
    EXPECT_EQ(rows, 3) << cut;
    EXPECT_TRUE(reader->last_line_truncated()) << cut;
    EXPECT_EQ(reader->truncation().rfind("x.csv:5:", 0), 0u) << reader->truncation();
    EXPECT_NE(reader->truncation().find("cut mid-row"), std::string::npos) << reader->truncation();
  }
  // A whole last row without a line end is a row, not a cut.
  std::string text = kHeader + "\n" + simple_rows(3);
  text.pop_back();
  auto reader = RecordingReader::from_memory(text, "x.csv");
  RecordingRow row;
  int rows = 0;
  while (reader->next(row) == ReadStatus::row) ++rows;
  EXPECT_EQ(rows, 3);
  EXPECT_FALSE(reader->last_line_truncated());
}

TEST(RecordingReader, CrOnlyLineEndsAreNamed) {
  std::string text = kHeader + "\n" + simple_rows(3);
  std::replace(text.begin(), text.end(), '\n', '\r');
  const ReadResult r = read_all(text);
  EXPECT_EQ(r.status, ReadStatus::error);
  EXPECT_EQ(r.error.rfind("x.csv:1: line ends are CR only", 0), 0u) << r.error;
}

TEST(RecordingReader, OpenReportsADirectory) {
  std::string error;
  auto reader = RecordingReader::open(std::filesystem::temp_directory_path().string(), error);
  EXPECT_EQ(reader, nullptr);
  EXPECT_NE(error.find(": is a directory, not a recording file"), std::string::npos) << error;
}

TEST(RecordingReader, OpenReportsMissingFile) {
  std::string error;
  auto reader = RecordingReader::open("/nonexistent/dir/rec.csv", error);
  EXPECT_EQ(reader, nullptr);
  EXPECT_EQ(error.rfind("/nonexistent/dir/rec.csv: cannot open: ", 0), 0u) << error;
}

TEST(RecordingReader, OpenReadsAFile) {
  const auto path = temp_file("open.csv");
  {
    std::ofstream f(path, std::ios::binary);
    f << kHeader << "\r\n" << simple_rows(5);
  }
  std::string error;
  auto reader = RecordingReader::open(path.string(), error);
  ASSERT_NE(reader, nullptr) << error;
  RecordingRow row;
  int n = 0;
  while (reader->next(row) == ReadStatus::row) ++n;
  EXPECT_EQ(n, 5);
  EXPECT_TRUE(reader->error().empty());
  reader.reset();
  std::filesystem::remove(path);
}

// A generated source of a million rows: the reader streams it without ever holding it.
class GeneratedSource final : public LineSource {
 public:
  explicit GeneratedSource(uint64_t rows) : rows_(rows) {}
  LineStatus next_line(std::string& line) override {
    if (emitted_ == 0) {
      line = kHeader;
    } else if (emitted_ <= rows_) {
      const uint64_t i = emitted_ - 1;
      line = std::to_string(i) + "e-2,0.1,0.2,0.3,0,0,9.81,0.4,0.5,0.6,0,0,9.81";
      if (i % 1000 == 999) line = std::to_string(i) + "e-2,nan,0.2,0.3,0,0,9.81,0.4,0.5,0.6,0,0,9.81";
    } else {
      return LineStatus::end;
    }
    ++emitted_;
    return LineStatus::ok;
  }

 private:
  uint64_t rows_;
  uint64_t emitted_ = 0;
};

TEST(RecordingReader, StreamsAMillionRows) {
  constexpr uint64_t kRows = 1000000;
  RecordingReader reader(std::make_unique<GeneratedSource>(kRows), "gen");
  RecordingRow row;
  uint64_t n = 0;
  double last_t = -1.0;
  while (reader.next(row) == ReadStatus::row) {
    ASSERT_GT(row.sample.t_s, last_t);
    last_t = row.sample.t_s;
    ++n;
  }
  EXPECT_TRUE(reader.error().empty()) << reader.error();
  EXPECT_EQ(n, kRows);
  EXPECT_EQ(reader.skipped_rows(), kRows / 1000);
  EXPECT_EQ(reader.first_skipped_line(), 1001u);
}

}  // namespace
