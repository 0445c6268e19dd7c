#include "elbowcal/firmware/mount.hpp"

#include <array>
#include <cmath>
#include <cstdio>

namespace elbowcal::firmware {

std::string check_mount(const Mat3& m) {
  if (!m.allFinite()) return "has a value that is not a finite number";
  const double off = (m * m.transpose() - Mat3::Identity()).cwiseAbs().maxCoeff();
  if (off > 1e-3) {
    char buf[160];
    std::snprintf(buf, sizeof buf,
                  "is not orthonormal (rows must be unit length and at right angles; M*M^T differs from I by %.3g)",
                  off);
    return buf;
  }
  if (m.determinant() < 0.0) {
    return "is a reflection (determinant -1), not a rotation: flip the sign of one row (one axis)";
  }
  return "";
}

std::string parse_axes(std::string_view text, Mat3& m) {
  Mat3 out = Mat3::Zero();
  int row = 0;
  std::size_t i = 0;
  while (i <= text.size()) {
    std::size_t end = text.find(',', i);
    if (end == std::string_view::npos) end = text.size();
    std::string_view word = text.substr(i, end - i);
    while (!word.empty() && word.front() == ' ') word.remove_prefix(1);
    while (!word.empty() && word.back() == ' ') word.remove_suffix(1);
    double sign = 1.0;
    if (!word.empty() && (word.front() == '-' || word.front() == '+')) {
      sign = word.front() == '-' ? -1.0 : 1.0;
      word.remove_prefix(1);
    }
    if (row >= 3 || word.size() != 1 || word[0] < 'x' || word[0] > 'z')
      return "must be three signed axes such as \"x,y,z\" or \"y,-x,z\"";
    out(row++, word[0] - 'x') = sign;
    i = end + 1;
  }
  if (row != 3) return "must be three signed axes such as \"x,y,z\" or \"y,-x,z\"";
  m = out;
  return "";
}

std::string format_mount(const Mat3& m) {
  std::string axes;
  for (int r = 0; r < 3; ++r) {
    int found = -1;
    for (int c = 0; c < 3; ++c) {
      const double v = m(r, c);
      if (std::fabs(std::fabs(v) - 1.0) < 1e-9) found = found < 0 ? c : 3;
      else if (std::fabs(v) > 1e-9) found = 3;
    }
    if (found < 0 || found > 2) {
      char buf[200];
      std::snprintf(buf, sizeof buf, "[[%g, %g, %g], [%g, %g, %g], [%g, %g, %g]]", m(0, 0), m(0, 1), m(0, 2), m(1, 0),
                    m(1, 1), m(1, 2), m(2, 0), m(2, 1), m(2, 2));
      return buf;
    }
    if (r > 0) axes += ',';
    if (m(r, found) < 0.0) axes += '-';
    axes += static_cast<char>('x' + found);
  }
  return axes;
}

const Mat3* signed_axis_rotations() {
  static const std::array<Mat3, kSignedAxisRotationCount> table = [] {
    std::array<Mat3, kSignedAxisRotationCount> t{};
    const int perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
    int n = 0;
    for (const auto& p : perms) {
      for (int s = 0; s < 8; ++s) {
        Mat3 m = Mat3::Zero();
        for (int r = 0; r < 3; ++r) m(r, p[r]) = (s >> r) & 1 ? -1.0 : 1.0;
        if (m.determinant() > 0.0 && n < kSignedAxisRotationCount) t[static_cast<std::size_t>(n++)] = m;
      }
    }
    return t;
  }();
  return table.data();
}

}  // namespace elbowcal::firmware
