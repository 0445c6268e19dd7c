#include "elbowcal/convert/pairing.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace elbowcal::convert {

namespace {

/// Median sample periods that differ by more than this are different rates.
constexpr double kRateTolerance = 0.01;
/// Times this close are the same sample: far below the microsecond of the vendors' clocks [s].
constexpr double kSameTime_s = 1e-9;

std::string fmt(const char* format, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

ImuSample values_of(const SeriesSample& s, bool has_mag) {
  ImuSample out;
  out.gyr_rad_s = s.gyr_rad_s;
  out.acc_m_s2 = s.acc_m_s2;
  out.mag = has_mag ? s.mag : Vec3::Zero();
  out.has_mag = has_mag;
  return out;
}

/// Messages about one series' missing samples and gaps.
void timing_warnings(const ImuSeries& series, const SeriesTiming& t, bool interpolated, std::vector<std::string>& out) {
  const uint64_t bridged = t.dropped_steps - std::min(t.dropped_steps, t.gaps);
  if (bridged) {
    std::string w = series.file;
    w += ": ";
    w += std::to_string(bridged);
    w += bridged == 1 ? " place" : " places";
    w += " with missing samples (a step over 1.5 sample periods), the first before line ";
    w += std::to_string(t.first_dropped_line);
    w += interpolated ? "; bridged by linear interpolation" : "; kept as they are (the time base)";
    out.push_back(w);
  }
  if (t.gaps) {
    std::string w = series.file;
    w += ':';
    w += std::to_string(t.first_gap_line);
    w += ": a gap of ";
    w += fmt("%.3f", t.first_gap_s);
    w += " s in time";
    if (t.gaps > 1) {
      w += " (";
      w += std::to_string(t.gaps);
      w += " gaps in all)";
    }
    w += ": nothing is interpolated across a gap; the recording keeps it, and elbow-replay starts afresh after it";
    out.push_back(w);
  }
}

}  // namespace

bool interpolate(const ImuSeries& series, double t_s, double max_step_s, std::size_t& cursor, ImuSample& out,
                 bool* on_sample) {
  const auto& s = series.samples;
  if (on_sample) *on_sample = false;
  if (s.empty() || !(t_s >= s.front().t_s - kSameTime_s) || !(t_s <= s.back().t_s + kSameTime_s)) return false;
  t_s = std::clamp(t_s, s.front().t_s, s.back().t_s);
  if (cursor >= s.size() || s[cursor].t_s > t_s) {
    // Back in time: the last sample at or before t_s.
    const auto after = std::upper_bound(s.begin(), s.end(), t_s,
                                        [](double t, const SeriesSample& x) { return t < x.t_s; });
    cursor = static_cast<std::size_t>(after - s.begin()) - 1;
  }
  while (cursor + 1 < s.size() && s[cursor + 1].t_s <= t_s) ++cursor;
  // Within kSameTime_s of a sample (clocks shifted by a sum that does not round exactly): that sample.
  for (std::size_t i = cursor; i <= cursor + 1 && i < s.size(); ++i) {
    if (std::fabs(s[i].t_s - t_s) <= kSameTime_s) {
      out = values_of(s[i], series.has_mag);
      if (on_sample) *on_sample = true;
      return true;
    }
  }
  const SeriesSample& a = s[cursor];
  const SeriesSample& b = s[cursor + 1];  // exists: a.t_s < t_s < back
  const double step = b.t_s - a.t_s;
  if (step > max_step_s) return false;
  const double w = (t_s - a.t_s) / step;
  out.gyr_rad_s = a.gyr_rad_s + w * (b.gyr_rad_s - a.gyr_rad_s);
  out.acc_m_s2 = a.acc_m_s2 + w * (b.acc_m_s2 - a.acc_m_s2);
  out.has_mag = series.has_mag;
  out.mag = series.has_mag ? Vec3(a.mag + w * (b.mag - a.mag)) : Vec3::Zero();
  return true;
}

bool pair_series(const ImuSeries& upper_in, const ImuSeries& fore_in, const PairingOptions& options,
                 PairingResult& out, std::string& error) {
  out = PairingResult{};
  for (const ImuSeries* s : {&upper_in, &fore_in}) {
    if (s->samples.empty()) {
      error = s->file;
      error += ": no samples";
      return false;
    }
  }
  const ImuSeries& upper = upper_in;
  ImuSeries shifted;
  const ImuSeries* fore_ptr = &fore_in;
  if (options.align_start) {
    const double shift_s = upper.samples.front().t_s - fore_in.samples.front().t_s;
    if (shift_s != 0.0) {
      shifted = fore_in;
      for (SeriesSample& s : shifted.samples) s.t_s += shift_s;
      fore_ptr = &shifted;
      std::string note = "--align-start: ";
      note += fore_in.file;
      note += "'s clock shifted by ";
      note += fmt("%.6f", shift_s);
      note += " s so that both start together";
      out.notes.push_back(note);
    }
  }
  const ImuSeries& fore = *fore_ptr;
  const SeriesTiming tu = timing(upper);
  const SeriesTiming tf = timing(fore);
  out.upper_rate_hz = tu.median_period_s > 0 ? 1.0 / tu.median_period_s : 0.0;
  out.fore_rate_hz = tf.median_period_s > 0 ? 1.0 / tf.median_period_s : 0.0;
  const double u0 = upper.samples.front().t_s, u1 = upper.samples.back().t_s;
  const double f0 = fore.samples.front().t_s, f1 = fore.samples.back().t_s;
  out.span_start_s = std::max(u0, f0);
  out.span_end_s = std::min(u1, f1);
  if (out.span_start_s > out.span_end_s) {
    error = "no common time: ";
    error += upper.file;
    error += " covers ";
    error += fmt("%.6f", u0);
    error += " .. ";
    error += fmt("%.6f", u1);
    error += " s and ";
    error += fore.file;
    error += " covers ";
    error += fmt("%.6f", f0);
    error += " .. ";
    error += fmt("%.6f", f1);
    error += " s (";
    error += upper.time_column;
    error += "); were the two recorded at the same time, on one clock? (--align-start makes both start together)";
    return false;
  }
  {
    std::string note = "common span ";
    note += fmt("%.6f", out.span_start_s);
    note += " .. ";
    note += fmt("%.6f", out.span_end_s);
    note += " s (upper's clock)";
    bool first_file = true;
    auto left_out = [&](const ImuSeries& s, double first_s, double last_s) {
      if (first_s <= 0 && last_s <= 0) return;
      note += first_file ? ": left out " : "; ";
      first_file = false;
      note += s.file;
      note += " first ";
      note += fmt("%.3f", first_s);
      note += " s, last ";
      note += fmt("%.3f", last_s);
      note += " s";
    };
    left_out(upper, out.span_start_s - u0, u1 - out.span_end_s);
    left_out(fore, out.span_start_s - f0, f1 - out.span_end_s);
    out.notes.push_back(note);
  }
  const bool grid = options.rate_hz > 0.0;
  const bool rates_differ = tu.median_period_s > 0 && tf.median_period_s > 0 &&
                            std::fabs(tu.median_period_s - tf.median_period_s) > kRateTolerance * tu.median_period_s;
  const double max_step_u = gap_threshold_s(tu.median_period_s);
  const double max_step_f = gap_threshold_s(tf.median_period_s);
  std::size_t cu = 0, cf = 0;
  uint64_t fore_interpolated = 0;
  auto add_row = [&](double t_out_s, const ImuSample& u, const ImuSample& f) {
    PairedSample p;
    p.t_s = t_out_s;
    p.upper = u;
    p.fore = f;
    out.rows.push_back(p);
  };
  if (!grid) {
    bool have_t0 = false;
    for (const SeriesSample& s : upper.samples) {
      if (s.t_s < out.span_start_s - kSameTime_s || s.t_s > out.span_end_s + kSameTime_s) continue;
      ImuSample f;
      bool exact = false;
      if (!interpolate(fore, s.t_s, max_step_f, cf, f, &exact)) {
        ++out.rows_in_gaps;
        continue;
      }
      if (!exact) ++fore_interpolated;
      if (!have_t0) {
        out.t0_s = s.t_s;
        have_t0 = true;
      }
      add_row(s.t_s - out.t0_s, values_of(s, upper.has_mag), f);
    }
    out.resampled = fore_interpolated > 0;
    std::string note;
    if (!out.resampled) {
      note = "time base: the upper IMU's samples; every forearm sample on the same time (no resampling)";
    } else {
      note = "time base: the upper IMU's samples; the forearm's linearly interpolated onto them (";
      note += std::to_string(fore_interpolated);
      note += " of ";
      note += std::to_string(out.rows.size());
      note += " rows between its samples)";
    }
    out.notes.push_back(note);
  } else {
    out.t0_s = out.span_start_s;
    const double step_s = 1.0 / options.rate_hz;
    const double tol_s = 1e-9 * step_s;
    for (uint64_t k = 0;; ++k) {
      const double t_out = static_cast<double>(k) * step_s;
      const double t = out.span_start_s + t_out;
      if (t > out.span_end_s + tol_s) break;
      const double tq = std::min(t, out.span_end_s);
      ImuSample u, f;
      if (!interpolate(upper, tq, max_step_u, cu, u) || !interpolate(fore, tq, max_step_f, cf, f)) {
        ++out.rows_in_gaps;
        continue;
      }
      add_row(t_out, u, f);
    }
    out.resampled = true;
    std::string note = "time base: a uniform ";
    note += fmt("%g", options.rate_hz);
    note += " Hz grid from the span's start (--rate); both IMUs linearly interpolated onto it";
    out.notes.push_back(note);
  }
  if (rates_differ) {
    std::string w = "the sample rates differ: ";
    w += upper.file;
    w += " ";
    w += fmt("%.3f", out.upper_rate_hz);
    w += " Hz, ";
    w += fore.file;
    w += " ";
    w += fmt("%.3f", out.fore_rate_hz);
    w += " Hz; ";
    w += grid ? std::string("both resampled onto the --rate grid") : std::string("the forearm resampled onto the upper IMU's sample times");
    w += " by linear interpolation (docs/convert.md)";
    out.warnings.push_back(w);
  }
  timing_warnings(upper, tu, grid, out.warnings);
  timing_warnings(fore, tf, true, out.warnings);
  if (out.rows_in_gaps) {
    std::string w = std::to_string(out.rows_in_gaps);
    w += " time-base samples fall in a gap of the other IMU (or of both) and are left out";
    out.warnings.push_back(w);
  }
  if (out.rows.empty()) {
    error = "no paired rows: the common span ";
    error += fmt("%.6f", out.span_start_s);
    error += " .. ";
    error += fmt("%.6f", out.span_end_s);
    error += " s holds no time where both IMUs have data";
    return false;
  }
  return true;
}

}  // namespace elbowcal::convert
