#include "elbowcal/drivers/lis3mdl.hpp"

#include <cmath>

namespace elbowcal::drivers {
namespace reg = lis3mdl;

namespace {

constexpr const char* lis3mdl_register_name(uint8_t r) { return reg::register_name(r); }

const reg::FullScaleEntry* find_range(int range_gauss) {
  for (const reg::FullScaleEntry& e : reg::kFullScaleTable)
    if (e.range_gauss == range_gauss) return &e;
  return nullptr;
}

int16_t le16(const uint8_t* p) { return static_cast<int16_t>(static_cast<uint16_t>(p[0] | (p[1] << 8))); }

double rate_hz(const Lis3mdlParams& p) {
  return p.fast_odr ? reg::kFastOdrRateHz[static_cast<int>(p.mode)] : reg::kDoRateHz[p.do_code & 0x07];
}

}  // namespace

bool validate(const Lis3mdlParams& p, hal::ErrorText& error) {
  if (static_cast<int>(p.mode) > 3) {
    error.set("LIS3MDL: operating mode %d is not 0..3", static_cast<int>(p.mode));
    return false;
  }
  if (!p.fast_odr && p.do_code > 7) {
    error.set("LIS3MDL: DO code %u is not 0..7", p.do_code);
    return false;
  }
  if (find_range(p.range_gauss) == nullptr) {
    error.set("LIS3MDL: full scale +-%d gauss is not one of +-4/8/12/16 gauss", p.range_gauss);
    return false;
  }
  if (const char* why = check_retry_params(p.retry); *why != '\0') {
    error.set("LIS3MDL: %s", why);
    return false;
  }
  return true;
}

Lis3mdl::Lis3mdl(hal::RegisterDevice& device, const hal::MonotonicClock& clock, const Lis3mdlParams& params)
    : RegisterDriver(device, clock, params.retry, lis3mdl_register_name), odr_hz_(0.0), period_ns_(0), scale_(0.0) {
  if (!validate(params, error_)) {
    retry_.fault_retry_interval_ns = 0;
    enter_fault();
    return;
  }
  const reg::FullScaleEntry& fs = *find_range(params.range_gauss);
  odr_hz_ = rate_hz(params);
  period_ns_ = static_cast<int64_t>(std::llround(1e9 / odr_hz_));
  scale_ = reg::kMicroTeslaPerGauss / fs.lsb_per_gauss;
  settings_ = lis3mdl_configuration(static_cast<uint8_t>(params.mode), params.fast_odr, params.do_code, fs.code,
                                    params.temperature);
  table_ = settings_;
}

bool Lis3mdl::start() {
  if (period_ns_ == 0) return false;
  const bool ok = run_init();
  last_data_ns_ = clock_.now_ns();
  return ok;
}

uint8_t Lis3mdl::multi() const {
  // Chip-specific auto-increment flag (hal/bus.hpp convention): the driver sets it, not the bus.
  return device_.kind() == hal::BusKind::i2c ? reg::kI2cAutoIncrement : reg::kSpiAutoIncrement;
}

void Lis3mdl::on_configured() {
  // The re-initialisation took several service() calls: the data watchdog starts again from now.
  last_data_ns_ = clock_.now_ns();
  rearms_without_data_ = 0;
  release_line_ = false;
}

// Reset sequence, one step per call: WHO_AM_I (bounded back-off), SOFT_RST, poll until it self-clears.
StepResult Lis3mdl::reset_step(int step, int64_t now_ns) {
  switch (step) {
    case 0: return probe_step(reg::kWhoAmI, reg::kWhoAmIValue, now_ns);
    case 1:
      if (!write(reg::kCtrlReg2, reg::kSoftRst)) return StepResult::failed;
      resume_after(now_ns, retry_.reset_poll_interval_ns);
      return StepResult::next;
    default: return poll_bit_clear_step(reg::kCtrlReg2, reg::kSoftRst, now_ns);
  }
}

void Lis3mdl::decode(std::span<const uint8_t, reg::kSampleBurstLength> raw, MagReading& out) const {
  int16_t axes[3];
  bool saturated = false;
  for (int i = 0; i < 3; ++i) {
    axes[i] = le16(&raw[2 * i]);
    saturated = saturated || axes[i] == INT16_MAX || axes[i] == INT16_MIN;
  }
  out.field_uT = Vec3(axes[0], axes[1], axes[2]) * scale_;
  out.saturated = saturated;
}

ReadStatus Lis3mdl::read_sample(int64_t t_ns, MagReading& out) {
  std::array<uint8_t, reg::kSampleBurstLength> raw{};
  if (!read_burst(reg::kOutXL, raw, multi())) {
    note_read_error();
    return ReadStatus::error;
  }
  note_read_ok();
  decode(raw, out);
  out.t_ns = t_ns;
  out.sequence = counters_.samples++;
  if (out.saturated) ++counters_.saturated_samples;
  last_data_ns_ = clock_.now_ns();
  rearms_without_data_ = 0;
  return ReadStatus::sample;
}

ReadStatus Lis3mdl::on_data_ready(int64_t edge_t_ns, MagReading& out) {
  if (state_ != DriverState::read) return ReadStatus::not_ready;
  const ReadStatus st = read_sample(edge_t_ns, out);
  // A failed read leaves DRDY high: service() reads again to release it.
  release_line_ = st == ReadStatus::error;
  return st;
}

ReadStatus Lis3mdl::poll(int64_t now_ns, MagReading& out) {
  if (state_ != DriverState::read) return ReadStatus::not_ready;
  uint8_t status = 0;
  if (!read(reg::kStatusReg, status)) {
    note_read_error();
    return ReadStatus::error;
  }
  note_read_ok();
  if ((status & reg::kZyxda) == 0) return ReadStatus::no_data;
  return read_sample(now_ns, out);
}

void Lis3mdl::service() {
  const int64_t now = clock_.now_ns();
  if (state_ == DriverState::read && release_line_) {
    std::array<uint8_t, reg::kSampleBurstLength> raw{};
    if (read_burst(reg::kOutXL, raw, multi())) release_line_ = false;
    else note_read_error();
  }
  if (state_ == DriverState::read &&
      now - last_data_ns_ > static_cast<int64_t>(retry_.watchdog_periods) * period_ns_) {
    if (rearms_without_data_ >= retry_.watchdog_max_rearms) {
      error_.set("%s addr 0x%02x reg 0x%02x (%s): no new data for %d periods after %d re-arms; re-initialising",
                 device_.bus_name(), device_.address(), reg::kStatusReg, reg::register_name(reg::kStatusReg),
                 retry_.watchdog_periods * (rearms_without_data_ + 1), rearms_without_data_);
      rearms_without_data_ = 0;
      begin_reinit();
    } else {
      // Reading the outputs releases a DRDY line that stayed high after a missed edge.
      std::array<uint8_t, reg::kSampleBurstLength> raw{};
      if (!read_burst(reg::kOutXL, raw, multi())) note_read_error();
      ++counters_.watchdog_rearms;
      ++rearms_without_data_;
    }
    last_data_ns_ = now;
  }
  service_common(now);
}

}  // namespace elbowcal::drivers
