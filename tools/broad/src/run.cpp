#include "elbowcal/broad/run.hpp"

namespace elbowcal::broad {
namespace {

template <class T>
std::vector<Quat> run_typed(const Trial& trial, const OrientationFilterParams& params, bool nine_d) {
  OrientationFilter<T> filter(params, 1.0 / trial.sampling_rate_hz);
  std::vector<Quat> out(trial.size());
  for (std::size_t i = 0; i < trial.size(); ++i) {
    if (nine_d) {
      filter.update(trial.gyr_rad_s[i], trial.acc_m_s2[i], trial.mag_uT[i]);
    } else {
      filter.update(trial.gyr_rad_s[i], trial.acc_m_s2[i]);
    }
    out[i] = filter.orientation();
  }
  return out;
}

}  // namespace

const char* to_string(ScalarKind k) {
  switch (k) {
    case ScalarKind::float32: return "float";
    case ScalarKind::float64: return "double";
    case ScalarKind::fixed: return "fixed";
  }
  return "?";
}

std::vector<Quat> run_filter(const Trial& trial, const OrientationFilterParams& params, bool nine_d,
                             ScalarKind scalar, uint64_t* saturations) {
  switch (scalar) {
    case ScalarKind::float32: return run_typed<float>(trial, params, nine_d);
    case ScalarKind::fixed: {
      Q7_24::saturation_count() = 0;
      auto out = run_typed<Q7_24>(trial, params, nine_d);
      if (saturations != nullptr) *saturations = Q7_24::saturation_count();
      return out;
    }
    case ScalarKind::float64: break;
  }
  return run_typed<double>(trial, params, nine_d);
}

}  // namespace elbowcal::broad
