// The Python module `elbowcal` (pybind11): the tracker over numpy arrays as elbow-replay runs it
// (track), and the orientation filter alone (OrientationFilter). Host-side only. docs/python.md.
//
// track() drives the tracker with the pieces elbow-replay uses (recording/replay_setup.hpp: the
// sample rate, the TrackerParams, skipped rows, the fit statistics; recording/input_checks.hpp: gaps,
// full scale, units, IMU order), row for row as the replay does, so its numbers are elbow-replay's on
// the same data (python/tests/test_track.py compares every column bit for bit).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <variant>
#include <vector>

#include "elbowcal/orientation_filter.hpp"
#include "elbowcal/recording/input_checks.hpp"
#include "elbowcal/recording/json_object.hpp"
#include "elbowcal/recording/output_csv.hpp"
#include "elbowcal/recording/replay_setup.hpp"
#include "elbowcal/recording/rom_report.hpp"
#include "elbowcal/range_of_motion.hpp"
#include "elbowcal/tracker.hpp"

namespace py = pybind11;

namespace {

using namespace elbowcal;
using namespace elbowcal::recording;

using DoubleArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

/// The name the input checks put in their messages; their "line" is the 0-based row index.
constexpr const char* kInputName = "arrays";

/// The parts appended in order (messages are built piecewise: GCC 12 gives a false -Wrestrict on
/// "lit" + std::string at -O3).
template <class... Parts>
std::string cat(const Parts&... parts) {
  std::string s;
  ((s += parts), ...);
  return s;
}

std::string shape_text(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t d = 0; d < a.ndim(); ++d) {
    if (d) s += ", ";
    s += std::to_string(a.shape(d));
  }
  if (a.ndim() == 1) s += ",";
  s += ")";
  return s;
}

/// `obj` as a C-contiguous float64 array of shape (rows,) (columns 0) or (rows, columns); rows < 0:
/// any row count. Raises TypeError (not real numbers) or ValueError (shape), naming `name`.
DoubleArray as_array(const py::handle& obj, const std::string& name, py::ssize_t rows, py::ssize_t columns) {
  if (obj.is_none()) throw py::type_error(name + ": required, got None");
  py::array a;
  try {
    a = py::module_::import("numpy").attr("asarray")(obj);
  } catch (const py::error_already_set& e) {
    throw py::type_error(cat(name, ": not convertible to a numpy array (", e.what(), ")"));
  }
  const char kind = a.dtype().kind();
  if (kind != 'f' && kind != 'i' && kind != 'u') {
    throw py::type_error(cat(name, ": dtype ", py::str(a.dtype()).cast<std::string>(),
                             " is not a real number type; give float (or integer) values"));
  }
  std::string expected = columns == 0 ? std::string("(N,)") : cat("(N, ", std::to_string(columns), ")");
  if (rows >= 0) {
    expected += " with N = ";
    expected += std::to_string(rows);
    expected += ", the rows of t";
  }
  const bool ndim_ok = columns == 0 ? a.ndim() == 1 : a.ndim() == 2 && a.shape(1) == columns;
  if (!ndim_ok || (rows >= 0 && a.shape(0) != rows)) {
    throw py::value_error(cat(name, ": shape ", shape_text(a), ", expected ", expected));
  }
  return DoubleArray::ensure(a);
}

const char* axis_letter(py::ssize_t c) { return c == 0 ? "x" : c == 1 ? "y" : "z"; }

/// The first non-finite value of `a` in row `row`, or -1.
py::ssize_t non_finite_column(const DoubleArray& a, py::ssize_t row) {
  const double* p = a.data() + row * 3;
  for (py::ssize_t c = 0; c < 3; ++c) {
    if (!std::isfinite(p[c])) return c;
  }
  return -1;
}

std::string value_text(double v) { return std::isnan(v) ? "nan" : v > 0 ? "inf" : "-inf"; }

/// A warnings category of its own, so that users can filter the input checks' findings.
py::object& input_warning_class() {
  static py::object cls;
  return cls;
}

void warn(const std::string& message) {
  if (PyErr_WarnEx(input_warning_class().ptr(), message.c_str(), 2) != 0) throw py::error_already_set();
}

struct TrackInput {
  DoubleArray t, gyr1, acc1, gyr2, acc2;
  bool has_mag1 = false, has_mag2 = false;
  DoubleArray mag1, mag2;
  bool has_rezero = false;
  DoubleArray rezero;  ///< 1: re-zero before this row's tick (the recording's rezero column), else 0
  py::ssize_t rows = 0;
};

/// Row `i` as the recording reader gives a CSV row (recording_reader.cpp): a non-finite value makes
/// the row not finite and its sensor values zero (the tracker never sees it).
RecordingRow make_row(const TrackInput& in, py::ssize_t i) {
  RecordingRow row;
  row.line = static_cast<uint64_t>(i);
  row.rezero = in.has_rezero && in.rezero.data()[i] == 1.0;
  const double t = in.t.data()[i];
  row.t_finite = std::isfinite(t);
  row.sample.t_s = row.t_finite ? t : 0.0;
  auto vec = [i](const DoubleArray& a) {
    const double* p = a.data() + i * 3;
    return Vec3(p[0], p[1], p[2]);
  };
  row.sample.upper.gyr_rad_s = vec(in.gyr1);
  row.sample.upper.acc_m_s2 = vec(in.acc1);
  row.sample.fore.gyr_rad_s = vec(in.gyr2);
  row.sample.fore.acc_m_s2 = vec(in.acc2);
  if (in.has_mag1) {
    row.sample.upper.mag = vec(in.mag1);
    row.sample.upper.has_mag = true;
  }
  if (in.has_mag2) {
    row.sample.fore.mag = vec(in.mag2);
    row.sample.fore.has_mag = true;
  }
  row.sample_finite = row.t_finite && is_finite(row.sample.upper) && is_finite(row.sample.fore);
  if (!row.sample_finite) {
    row.sample.upper = ImuSample{};
    row.sample.fore = ImuSample{};
    row.sample.upper.has_mag = in.has_mag1;
    row.sample.fore.has_mag = in.has_mag2;
  }
  return row;
}

/// Validates the inputs: shapes, dtypes, finite values (unless skipped) and t strictly increasing.
TrackInput validate(const py::object& t, const py::object& gyr1, const py::object& acc1, const py::object& gyr2,
                    const py::object& acc2, const py::object& mag1, const py::object& mag2, const py::object& rezero,
                    bool skip_nonfinite) {
  TrackInput in;
  in.t = as_array(t, "t", -1, 0);
  in.rows = in.t.shape(0);
  if (in.rows == 0) throw py::value_error("t: no rows (shape (0,)); a recording needs at least one sample");
  in.gyr1 = as_array(gyr1, "gyr1", in.rows, 3);
  in.acc1 = as_array(acc1, "acc1", in.rows, 3);
  in.gyr2 = as_array(gyr2, "gyr2", in.rows, 3);
  in.acc2 = as_array(acc2, "acc2", in.rows, 3);
  in.has_mag1 = !mag1.is_none();
  in.has_mag2 = !mag2.is_none();
  if (in.has_mag1) in.mag1 = as_array(mag1, "mag1", in.rows, 3);
  if (in.has_mag2) in.mag2 = as_array(mag2, "mag2", in.rows, 3);
  in.has_rezero = !rezero.is_none();
  if (in.has_rezero) {
    const py::array as_given = py::module_::import("numpy").attr("asarray")(rezero);
    // bool is fine here (a flag per row); as_array takes numbers only.
    const py::object numbers = as_given.dtype().kind() == 'b' ? py::object(as_given.attr("astype")("float64"))
                                                               : py::object(as_given);
    in.rezero = as_array(numbers, "rezero", in.rows, 0);
    for (py::ssize_t i = 0; i < in.rows; ++i) {
      const double v = in.rezero.data()[i];
      if (v != 0.0 && v != 1.0 && !std::isnan(v)) {  // NaN: an empty cell, as 0
        throw py::value_error(cat("rezero: row ", std::to_string(i), " is ", py::repr(py::float_(v)).cast<std::string>(),
                                  "; it must be 0 or 1 (1: re-zero before this row's tick)"));
      }
    }
  }

  struct Named {
    const char* name;
    const DoubleArray* array;
  };
  std::vector<Named> vectors = {{"gyr1", &in.gyr1}, {"acc1", &in.acc1}, {"gyr2", &in.gyr2}, {"acc2", &in.acc2}};
  if (in.has_mag1) vectors.push_back({"mag1", &in.mag1});
  if (in.has_mag2) vectors.push_back({"mag2", &in.mag2});
  const char* hint = "; elbow-replay skips such rows (the tracker never sees them): pass nonfinite='skip' to do the same";
  bool have_last = false;
  double last_t = 0.0;
  py::ssize_t last_row = 0;
  const double* tp = in.t.data();
  for (py::ssize_t i = 0; i < in.rows; ++i) {
    if (!std::isfinite(tp[i])) {
      if (!skip_nonfinite) {
        throw py::value_error(cat("t: row ", std::to_string(i), " is ", value_text(tp[i]), hint));
      }
    } else {
      if (have_last && !(tp[i] > last_t)) {
        throw py::value_error(cat("t: row ", std::to_string(i), " (t = ", py::repr(py::float_(tp[i])).cast<std::string>(),
                                  ") is not after row ", std::to_string(last_row), " (t = ",
                                  py::repr(py::float_(last_t)).cast<std::string>(), "): t must increase strictly"));
      }
      have_last = true;
      last_t = tp[i];
      last_row = i;
    }
    if (skip_nonfinite) continue;
    for (const Named& v : vectors) {
      const py::ssize_t c = non_finite_column(*v.array, i);
      if (c < 0) continue;
      throw py::value_error(cat(v.name, ": row ", std::to_string(i), ", column ", std::to_string(c), " (", v.name, "_",
                                axis_letter(c), ") is ", value_text(v.array->data()[i * 3 + c]), hint));
    }
  }
  return in;
}

/// One replay over validated arrays, as elbow-replay's Replay runs one over a CSV.
class ArrayReplay {
 public:
  ArrayReplay(const TrackInput& in, ArmSide side, bool heading_set, HeadingMode heading, double zero_at_t_s,
              bool startup_until_timeout)
      : in_(in), checks_(InputUnits{}) {
    setup_.side = side;
    setup_.heading_set = heading_set;
    setup_.heading = heading;
    setup_.zero_at_t_s = zero_at_t_s;
    setup_.startup_until_timeout = startup_until_timeout;
  }

  /// Runs the tracker and fills the columns. Returns an error message (the input checks found the
  /// result meaningless, as elbow-replay's exit 1) or an empty string.
  std::string run(std::array<double*, kOutputColumns.size()>& numbers,
                  std::array<std::vector<const char*>, kOutputColumns.size()>& texts) {
    const std::size_t n = static_cast<std::size_t>(in_.rows);
    std::vector<RecordingRow> ahead;
    for (std::size_t i = 0; i < n && i < kRateProbeRows; ++i) ahead.push_back(make_row(in_, static_cast<py::ssize_t>(i)));
    const SampleRateEstimate rate = estimate_sample_rate(ahead);
    rate_ = rate;
    std::string error = checks_.check_probe(ahead, rate.median_period_s, rate.differences, kInputName);
    if (!error.empty()) return error;
    setup_.sample_rate_hz = rate.sample_rate_hz;
    params_ = replay_tracker_params(setup_);
    tracker_ = std::make_unique<ElbowTracker>(params_);
    for (std::size_t i = 0; i < n; ++i) {
      RecordingRow row = i < ahead.size() ? ahead[i] : make_row(in_, static_cast<py::ssize_t>(i));
      if (!row.sample_finite) {  // counted before the checks mark rows beyond full scale, as the reader does
        if (skipped_rows_ == 0) first_skipped_row_ = i;
        ++skipped_rows_;
      }
      const OutputRecord record = process(row);
      rom_.add(record.tracker, 1.0 / rate_.sample_rate_hz);
      const OutputCells cells = output_cells(record);
      for (std::size_t c = 0; c < kOutputColumns.size(); ++c) {
        if (cells.is_text[c]) {
          texts[c][i] = cells.text[c];
        } else {
          numbers[c][i] = cells.number[c];
        }
      }
    }
    return finish_checks();
  }

  /// The summary: elbow-replay --summary-json's keys that apply to arrays, in its order.
  std::string summary_json() const;
  const std::vector<InputWarning>& warnings() const { return checks_.warnings(); }

 private:
  OutputRecord process(RecordingRow& row);
  std::string finish_checks();
  uint64_t total_ticks() const { return ticks_before_ + tracker_->summary().ticks; }

  const TrackInput& in_;
  ReplayTrackerSetup setup_;
  TrackerParams params_;
  InputChecks checks_;
  SampleRateEstimate rate_;
  std::unique_ptr<ElbowTracker> tracker_;
  uint64_t ticks_before_ = 0;
  uint64_t skipped_before_ = 0;
  uint64_t skipped_rows_ = 0;
  std::size_t first_skipped_row_ = 0;
  TrackerOutput last_out_;
  bool have_last_out_ = false;
  TrackerOutput last_axes_out_;
  bool have_axes_ = false;
  double first_t_s_ = 0.0;
  double last_t_s_ = 0.0;
  bool have_t_ = false;
  FitStats fit_;
  uint64_t rezeros_ = 0;  ///< rows with rezero 1
  RangeOfMotion rom_;  ///< over every output row, as elbow-replay's (about 290 kB: ArrayReplay lives on the heap)
};

OutputRecord ArrayReplay::process(RecordingRow& row) {
  if (checks_.add_row(row)) {  // a gap: a new tracker, as elbow-replay's restart_after_gap
    ticks_before_ += tracker_->summary().ticks;
    skipped_before_ += tracker_->summary().skipped_samples;
    params_.zero_at_t_s = std::numeric_limits<double>::quiet_NaN();
    tracker_ = std::make_unique<ElbowTracker>(params_);
  }
  if (row.t_finite) {
    if (!have_t_) first_t_s_ = row.sample.t_s;
    have_t_ = true;
    last_t_s_ = row.sample.t_s;
  }
  if (row.rezero) {  // before the tick it preceded on the device, as elbow-replay
    tracker_->request_rezero();
    ++rezeros_;
  }
  if (!row.sample_finite) {
    fit_.add_hold(HoldReason::bad_sample);
    return skipped_row_record(have_last_out_ ? &last_out_ : nullptr, row);
  }
  const TrackerOutput out = tracker_->tick(row.sample);
  last_out_ = out;
  have_last_out_ = true;
  fit_.add_tick(out, tracker_->axis_estimator());
  if (out.axes_valid) {
    last_axes_out_ = out;
    have_axes_ = true;
  }
  return make_output_record(out);
}

std::string ArrayReplay::finish_checks() {
  ImuOrderInput order;
  order.zero_pose_taken = tracker_->summary().zero_pose_taken;
  order.axes_valid = have_axes_;
  order.axes_converged = tracker_->axis_estimator().converged();
  order.acc_dir_upper = tracker_->zero_pose_detector().zero_pose().acc_dir_upper;
  order.acc_dir_fore = tracker_->zero_pose_detector().zero_pose().acc_dir_fore;
  order.flexion_axis_upper = last_axes_out_.flexion_axis_upper;
  order.pronation_axis_fore = last_axes_out_.pronation_axis_fore;
  return checks_.finish(order, kInputName);
}

std::string ArrayReplay::summary_json() const {
  const TrackerSummary& s = tracker_->summary();
  JsonObject j;
  j.integer("samples", static_cast<uint64_t>(in_.rows));
  j.integer("ticks", total_ticks());
  j.number("t_first_s", first_t_s_);
  j.number("t_last_s", last_t_s_);
  j.number("sample_rate_hz", rate_.sample_rate_hz);
  j.integer("sample_rate_differences", rate_.differences);
  j.integer("skipped_nan_rows", skipped_rows_);
  j.key("first_skipped_row");
  j.text += skipped_rows_ ? std::to_string(first_skipped_row_) : "null";
  j.integer("tracker_skipped_samples", skipped_before_ + s.skipped_samples);
  {
    std::string list = "[";
    for (std::size_t i = 0; i < checks_.warnings().size(); ++i) {
      JsonObject w;
      w.string("check", checks_.warnings()[i].check);
      w.string("message", checks_.warnings()[i].message);
      if (i) list += ',';
      list += w.done();
    }
    list += ']';
    j.raw("warnings", list);
    j.raw("input_checks", checks_.json());
  }
  j.string("heading", setup_.heading_set ? heading_option_name(setup_.heading) : heading_option_name(params_.heading));
  j.string("heading_source", setup_.heading_set ? "option" : "tracker_default");
  j.integer("heading_source_switches", s.heading_source_switches);
  j.integer("constraint_heading_ticks", s.constraint_heading_ticks);
  j.boolean("magnetometer_handover", s.magnetometer_handover);
  j.number_or_null("magnetometer_handover_t_s", s.magnetometer_handover, s.magnetometer_handover_t_s);
  j.string("side", setup_.side == ArmSide::left ? "left" : "right");
  j.string("side_source", "option");
  append_run_summary(j, *tracker_, rezeros_, have_last_out_ ? &last_out_ : nullptr,
                     have_axes_ ? &last_axes_out_ : nullptr, fit_);
  j.raw("rom", rom_json(rom_.summary()));
  return j.done();
}

ArmSide parse_side(const std::string& side) {
  if (side == "right") return ArmSide::right;
  if (side == "left") return ArmSide::left;
  throw py::value_error(cat("side: must be 'left' or 'right', not '", side, "'"));
}

HeadingMode parse_heading(const std::string& heading) {
  if (heading == "6d") return HeadingMode::imu_6d;
  if (heading == "9d") return HeadingMode::mag_9d;
  if (heading == "auto") return HeadingMode::automatic;
  throw py::value_error(cat("heading: must be '6d', '9d' or 'auto', not '", heading, "'"));
}

py::dict track(const py::object& t, const py::object& gyr1, const py::object& acc1, const py::object& gyr2,
               const py::object& acc2, const py::object& mag1, const py::object& mag2, const std::string& side,
               const std::string& heading, const py::object& zero_at, const py::object& rezero,
               const std::string& nonfinite, bool startup_until_timeout) {
  const ArmSide arm_side = parse_side(side);
  const HeadingMode mode = parse_heading(heading);
  if (nonfinite != "raise" && nonfinite != "skip") {
    throw py::value_error(cat("nonfinite: must be 'raise' or 'skip', not '", nonfinite, "'"));
  }
  double zero_at_t_s = std::numeric_limits<double>::quiet_NaN();
  if (!zero_at.is_none()) {
    try {
      zero_at_t_s = zero_at.cast<double>();
    } catch (const py::cast_error&) {
      throw py::type_error("zero_at: must be a time in seconds (a number) or None");
    }
    if (!std::isfinite(zero_at_t_s)) throw py::value_error("zero_at: must be a finite time in seconds");
  }
  const TrackInput in = validate(t, gyr1, acc1, gyr2, acc2, mag1, mag2, rezero, nonfinite == "skip");
  if (mode == HeadingMode::mag_9d && !(in.has_mag1 && in.has_mag2)) {
    throw py::value_error("heading '9d' needs both magnetometers: mag1 and mag2");
  }

  const std::size_t n = static_cast<std::size_t>(in.rows);
  std::array<py::array_t<double>, kOutputColumns.size()> number_arrays;
  std::array<double*, kOutputColumns.size()> numbers{};
  std::array<std::vector<const char*>, kOutputColumns.size()> texts;
  for (std::size_t c = 0; c < kOutputColumns.size(); ++c) {
    number_arrays[c] = py::array_t<double>(static_cast<py::ssize_t>(n));
    numbers[c] = number_arrays[c].mutable_data();
    std::fill(numbers[c], numbers[c] + n, std::numeric_limits<double>::quiet_NaN());
    texts[c].assign(n, nullptr);
  }
  const auto replay = std::make_unique<ArrayReplay>(in, arm_side, true, mode, zero_at_t_s, startup_until_timeout);
  std::string error;
  {
    py::gil_scoped_release release;  // the arrays are ours and numpy-owned buffers stay alive
    error = replay->run(numbers, texts);
  }
  if (!error.empty()) throw py::value_error(error);
  for (const InputWarning& w : replay->warnings()) warn(w.message);

  py::dict result;
  const py::module_ numpy = py::module_::import("numpy");
  for (std::size_t c = 0; c < kOutputColumns.size(); ++c) {
    bool is_text = false;
    for (const char* s : texts[c]) is_text = is_text || s != nullptr;
    // state, hold and heading_source are text columns; heading_rating is one only with a label.
    const std::string column = kOutputColumns[c];
    if (column == "state" || column == "hold" || column == "heading_source") is_text = true;
    if (!is_text) {
      result[kOutputColumns[c]] = number_arrays[c];
      continue;
    }
    py::list values(n);
    std::vector<std::pair<const char*, py::str>> cache;  // a few distinct labels
    for (std::size_t i = 0; i < n; ++i) {
      const char* s = texts[c][i] ? texts[c][i] : "";
      py::object v;
      for (const auto& [key, str] : cache) {
        if (key == s) v = str;
      }
      if (!v) {
        cache.emplace_back(s, py::str(s));
        v = cache.back().second;
      }
      values[i] = v;
    }
    result[kOutputColumns[c]] = numpy.attr("array")(values, py::arg("dtype") = "str");
  }
  result["summary"] = py::module_::import("json").attr("loads")(replay->summary_json());
  return result;
}

// ---------------------------------------------------------------------------------------------
// OrientationFilter

class PyOrientationFilter {
 public:
  PyOrientationFilter(double rate_hz, const OrientationFilterParams& params, const std::string& scalar)
      : scalar_(scalar), rate_hz_(rate_hz), filter_(make_filter(rate_hz, params, scalar)) {}

  py::array_t<double> update(const py::object& gyr, const py::object& acc, const py::object& mag) {
    const DoubleArray g = as_array(gyr, "gyr", -1, 0);
    const DoubleArray a = as_array(acc, "acc", -1, 0);
    if (g.shape(0) != 3) throw py::value_error(cat("gyr: shape ", shape_text(g), ", expected (3,)"));
    if (a.shape(0) != 3) throw py::value_error(cat("acc: shape ", shape_text(a), ", expected (3,)"));
    Vec3 m = Vec3::Zero();
    if (!mag.is_none()) {
      const DoubleArray ma = as_array(mag, "mag", -1, 0);
      if (ma.shape(0) != 3) throw py::value_error(cat("mag: shape ", shape_text(ma), ", expected (3,)"));
      m = Vec3(ma.data()[0], ma.data()[1], ma.data()[2]);
    }
    step(Vec3(g.data()[0], g.data()[1], g.data()[2]), Vec3(a.data()[0], a.data()[1], a.data()[2]), m, !mag.is_none());
    return orientation();
  }

  py::array_t<double> run(const py::object& gyr, const py::object& acc, const py::object& mag) {
    const DoubleArray g = as_array(gyr, "gyr", -1, 3);
    const py::ssize_t n = g.shape(0);
    const DoubleArray a = as_array(acc, "acc", n, 3);
    DoubleArray ma;
    const bool nine_d = !mag.is_none();
    if (nine_d) ma = as_array(mag, "mag", n, 3);
    py::array_t<double> out({n, py::ssize_t{4}});
    double* o = out.mutable_data();
    {
      py::gil_scoped_release release;
      for (py::ssize_t i = 0; i < n; ++i) {
        const double* gp = g.data() + i * 3;
        const double* ap = a.data() + i * 3;
        const Vec3 m = nine_d ? Vec3(ma.data()[i * 3], ma.data()[i * 3 + 1], ma.data()[i * 3 + 2]) : Vec3::Zero();
        step(Vec3(gp[0], gp[1], gp[2]), Vec3(ap[0], ap[1], ap[2]), m, nine_d);
        const Quat q = std::visit([](const auto& f) { return f.orientation(); }, filter_);
        o[i * 4 + 0] = q.w();
        o[i * 4 + 1] = q.x();
        o[i * 4 + 2] = q.y();
        o[i * 4 + 3] = q.z();
      }
    }
    return out;
  }

  py::array_t<double> orientation() const { return quat_array(std::visit([](const auto& f) { return f.orientation(); }, filter_)); }
  py::array_t<double> orientation_6d() const {
    return quat_array(std::visit([](const auto& f) { return f.orientation_6d(); }, filter_));
  }
  py::array_t<double> gyro_bias() const {
    const Vec3 b = std::visit([](const auto& f) { return f.gyro_bias_rad_s(); }, filter_);
    py::array_t<double> out(3);
    for (int i = 0; i < 3; ++i) out.mutable_data()[i] = b[i];
    return out;
  }
  bool is_resting() const { return std::visit([](const auto& f) { return f.is_resting(); }, filter_); }
  bool mag_disturbed() const { return std::visit([](const auto& f) { return f.mag_disturbed(); }, filter_); }
  uint64_t rejected_inputs() const { return std::visit([](const auto& f) { return f.rejected_inputs(); }, filter_); }
  void reset() {
    std::visit([](auto& f) { f.reset(); }, filter_);
  }
  const std::string& scalar() const { return scalar_; }
  double rate_hz() const { return rate_hz_; }
  OrientationFilterParams params() const { return std::visit([](const auto& f) { return f.params(); }, filter_); }

 private:
  void step(const Vec3& gyr, const Vec3& acc, const Vec3& mag, bool nine_d) {
    std::visit(
        [&](auto& f) {
          if (nine_d) {
            f.update(gyr, acc, mag);
          } else {
            f.update(gyr, acc);
          }
        },
        filter_);
  }
  static py::array_t<double> quat_array(const Quat& q) {
    py::array_t<double> out(4);
    double* o = out.mutable_data();
    o[0] = q.w();
    o[1] = q.x();
    o[2] = q.y();
    o[3] = q.z();
    return out;
  }

  using AnyFilter = std::variant<OrientationFilter<double>, OrientationFilter<float>, OrientationFilter<Q7_24>>;
  static AnyFilter make_filter(double rate_hz, const OrientationFilterParams& params, const std::string& scalar) {
    // Above 1 Hz: the filter takes periods under 1 s (else it would quietly use 0.01 s).
    if (!(std::isfinite(rate_hz) && rate_hz > 1.0)) {
      throw py::value_error(
          cat("rate_hz: must be a finite sample rate above 1 Hz, not ", py::repr(py::float_(rate_hz)).cast<std::string>()));
    }
    const double period_s = 1.0 / rate_hz;
    if (scalar == "double") return OrientationFilter<double>(params, period_s);
    if (scalar == "float") return OrientationFilter<float>(params, period_s);
    if (scalar == "fixed") return OrientationFilter<Q7_24>(params, period_s);
    throw py::value_error(cat("scalar: must be 'double', 'float' or 'fixed', not '", scalar, "'"));
  }

  std::string scalar_;
  double rate_hz_;
  AnyFilter filter_;
};

}  // namespace

PYBIND11_MODULE(elbowcal, m) {
  m.doc() =
      "elbowcal: the elbow tracker and its orientation filter over numpy arrays (docs/python.md).\n"
      "track() gives elbow-replay's output columns and summary; OrientationFilter the filter alone.";

  input_warning_class() = py::reinterpret_steal<py::object>(
      PyErr_NewException("elbowcal.InputWarning", PyExc_UserWarning, nullptr));
  m.attr("InputWarning") = input_warning_class();
  py::list columns;
  for (const char* c : kOutputColumns) columns.append(c);
  m.attr("OUTPUT_COLUMNS") = py::tuple(columns);

  m.def("track", &track, py::arg("t"), py::arg("gyr1"), py::arg("acc1"), py::arg("gyr2"), py::arg("acc2"),
        py::arg("mag1") = py::none(), py::arg("mag2") = py::none(), py::arg("side") = "right",
        py::arg("heading") = "auto", py::arg("zero_at") = py::none(), py::kw_only(), py::arg("rezero") = py::none(),
        py::arg("nonfinite") = "raise", py::arg("startup_until_timeout") = false,
        R"doc(Runs the elbow tracker over a recording, as elbow-replay does on the same data.

t: (N,) times [s], strictly increasing. gyr1, acc1 (IMU1, upper arm), gyr2, acc2 (IMU2, forearm):
(N, 3) [rad/s], [m/s^2]. mag1, mag2: (N, 3), any unit, optional (without them the filters run 6D).
side: 'right' or 'left'. heading: '6d', '9d' or 'auto'. zero_at: time of the zero pose [s], or None
(the first still stretch). rezero: (N,) 0/1 or bool, or None: 1 re-zeroes before that row's tick (the
recording's rezero column, elbowd's raw log). nonfinite: 'raise' (default: a ValueError naming the argument and row) or
'skip' (such rows are not ticked, as elbow-replay skips NaN rows). startup_until_timeout: as
elbow-replay --startup-until-timeout.

Returns a dict: one numpy array per output column (OUTPUT_COLUMNS, elbow-replay's output CSV; NaN where
the CSV cell is empty; state, hold and heading_source as str arrays, '' where empty), and 'summary':
elbow-replay --summary-json's content for arrays (a 'line' there is the 0-based row index).
The input checks' warnings are issued as elbowcal.InputWarning; their errors raise ValueError.)doc");

  py::class_<OrientationFilterParams>(m, "OrientationFilterParams",
                                      "The orientation filter's tuning (core/include/elbowcal/orientation_filter_types.hpp).")
      .def(py::init<>())
      .def_readwrite("tau_acc_s", &OrientationFilterParams::tau_acc_s)
      .def_readwrite("tau_mag_s", &OrientationFilterParams::tau_mag_s)
      .def_readwrite("end_startup_at_rest_end", &OrientationFilterParams::end_startup_at_rest_end)
      .def_readwrite("motion_bias_estimation", &OrientationFilterParams::motion_bias_estimation)
      .def_readwrite("rest_bias_estimation", &OrientationFilterParams::rest_bias_estimation)
      .def_readwrite("heading_bias_estimation", &OrientationFilterParams::heading_bias_estimation)
      .def_readwrite("mag_disturbance_rejection", &OrientationFilterParams::mag_disturbance_rejection)
      .def_readwrite("bias_sigma_init_rad_s", &OrientationFilterParams::bias_sigma_init_rad_s)
      .def_readwrite("bias_forgetting_time_s", &OrientationFilterParams::bias_forgetting_time_s)
      .def_readwrite("bias_sigma_motion_rad_s", &OrientationFilterParams::bias_sigma_motion_rad_s)
      .def_readwrite("bias_sigma_rest_rad_s", &OrientationFilterParams::bias_sigma_rest_rad_s)
      .def_readwrite("bias_max_rad_s", &OrientationFilterParams::bias_max_rad_s)
      .def_readwrite("rest_filter_tau_s", &OrientationFilterParams::rest_filter_tau_s)
      .def_readwrite("rest_min_s", &OrientationFilterParams::rest_min_s)
      .def_readwrite("rest_gyr_th_rad_s", &OrientationFilterParams::rest_gyr_th_rad_s)
      .def_readwrite("rest_acc_th_m_s2", &OrientationFilterParams::rest_acc_th_m_s2)
      .def_readwrite("mag_current_tau_s", &OrientationFilterParams::mag_current_tau_s)
      .def_readwrite("mag_ref_tau_s", &OrientationFilterParams::mag_ref_tau_s)
      .def_readwrite("mag_norm_th", &OrientationFilterParams::mag_norm_th)
      .def_readwrite("mag_dip_th_deg", &OrientationFilterParams::mag_dip_th_deg)
      .def_readwrite("mag_new_time_s", &OrientationFilterParams::mag_new_time_s)
      .def_readwrite("mag_new_first_time_s", &OrientationFilterParams::mag_new_first_time_s)
      .def_readwrite("mag_new_min_gyr_rad_s", &OrientationFilterParams::mag_new_min_gyr_rad_s)
      .def_readwrite("mag_min_undisturbed_s", &OrientationFilterParams::mag_min_undisturbed_s)
      .def_readwrite("mag_max_rejection_s", &OrientationFilterParams::mag_max_rejection_s)
      .def_readwrite("mag_rejection_factor", &OrientationFilterParams::mag_rejection_factor);

  py::class_<PyOrientationFilter>(m, "OrientationFilter",
                                  R"doc(The orientation filter alone (docs/filter.md), one IMU.

OrientationFilter(rate_hz, params=None, scalar='double'): the gains are computed once from the sample
period 1 / rate_hz (the updates are trig-free), so the rate is fixed per filter. scalar: the filter's
arithmetic, 'double', 'float' or 'fixed' (Q7.24, as on a core without an FPU). Quaternions are
[w, x, y, z], Hamilton, sensor -> ENU (z up).)doc")
      .def(py::init([](double rate_hz, const py::object& params, const std::string& scalar) {
             const OrientationFilterParams p = params.is_none() ? OrientationFilterParams{}
                                                                : params.cast<OrientationFilterParams>();
             return std::make_unique<PyOrientationFilter>(rate_hz, p, scalar);
           }),
           py::arg("rate_hz"), py::arg("params") = py::none(), py::arg("scalar") = "double")
      .def("update", &PyOrientationFilter::update, py::arg("gyr"), py::arg("acc"), py::arg("mag") = py::none(),
           "One sample: gyr (3,) [rad/s], acc (3,) [m/s^2], mag (3,) any unit or None (6D). Returns the "
           "orientation (4,) [w, x, y, z]. A non-finite gyr/acc sample is ignored (rejected_inputs counts "
           "it); a non-finite mag makes the sample 6D.")
      .def("run", &PyOrientationFilter::run, py::arg("gyr"), py::arg("acc"), py::arg("mag") = py::none(),
           "N samples: gyr, acc (N, 3), mag (N, 3) or None. Continues from the filter's state; returns "
           "the orientation after each sample, (N, 4) [w, x, y, z] (the same as N update() calls).")
      .def("reset", &PyOrientationFilter::reset, "Back to the initial state (identity, zero bias).")
      .def_property_readonly("orientation", &PyOrientationFilter::orientation, "Current orientation (4,) [w, x, y, z].")
      .def_property_readonly("orientation_6d", &PyOrientationFilter::orientation_6d,
                             "Orientation without the heading correction (4,) [w, x, y, z].")
      .def_property_readonly("gyro_bias_rad_s", &PyOrientationFilter::gyro_bias, "Gyro bias estimate (3,) [rad/s].")
      .def_property_readonly("is_resting", &PyOrientationFilter::is_resting)
      .def_property_readonly("mag_disturbed", &PyOrientationFilter::mag_disturbed)
      .def_property_readonly("rejected_inputs", &PyOrientationFilter::rejected_inputs)
      .def_property_readonly("scalar", &PyOrientationFilter::scalar)
      .def_property_readonly("rate_hz", &PyOrientationFilter::rate_hz)
      .def_property_readonly("params", &PyOrientationFilter::params);
}
