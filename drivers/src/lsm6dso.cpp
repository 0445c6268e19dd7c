#include "elbowcal/drivers/lsm6dso.hpp"

#include <cmath>

namespace elbowcal::drivers {
namespace reg = lsm6dso;

namespace {

constexpr const char* lsm6dso_register_name(uint8_t r) { return reg::register_name(r); }

const reg::OdrEntry* find_odr(double rate_hz) {
  for (const reg::OdrEntry& e : reg::kOdrTable)
    if (e.rate_hz == rate_hz) return &e;
  return nullptr;
}

int16_t le16(const uint8_t* p) { return static_cast<int16_t>(static_cast<uint16_t>(p[0] | (p[1] << 8))); }

bool at_limit(int16_t v) { return v == INT16_MAX || v == INT16_MIN; }

}  // namespace

const Lsm6dsoVariant* find_lsm6dso_variant(std::string_view name) {
  for (const Lsm6dsoVariant& v : kLsm6dsoVariants)
    if (name == v.name) return &v;
  return nullptr;
}

const AccelRange* find_accel_range(const Lsm6dsoVariant& v, int range_g) {
  for (const AccelRange& r : v.accel)
    if (r.range_g == range_g) return &r;
  return nullptr;
}

const GyroRange* find_gyro_range(const Lsm6dsoVariant& v, int range_dps) {
  for (const GyroRange& r : v.gyro)
    if (r.range_dps == range_dps) return &r;
  return nullptr;
}

bool validate(const Lsm6dsoParams& p, hal::ErrorText& error) {
  if (p.variant == nullptr) {
    error.set("lsm6dso: no chip variant given");
    return false;
  }
  if (find_odr(p.odr_hz) == nullptr) {
    error.set("%s: output data rate %g Hz is not one of 12.5, 26, 52, 104, 208, 416, 833, 1666, 3332, 6664 Hz",
              p.variant->name, p.odr_hz);
    return false;
  }
  if (find_accel_range(*p.variant, p.accel_range_g) == nullptr) {
    error.set("%s: accelerometer full scale +-%d g is not one of +-%d/%d/%d/%d g", p.variant->name, p.accel_range_g,
              p.variant->accel[0].range_g, p.variant->accel[1].range_g, p.variant->accel[2].range_g,
              p.variant->accel[3].range_g);
    return false;
  }
  if (find_gyro_range(*p.variant, p.gyro_range_dps) == nullptr) {
    error.set("%s: gyroscope full scale +-%d dps is not one of +-125/250/500/1000/2000 dps", p.variant->name,
              p.gyro_range_dps);
    return false;
  }
  if (const char* why = check_retry_params(p.retry); *why != '\0') {
    error.set("%s: %s", p.variant->name, why);
    return false;
  }
  if (p.boot_wait_ns < 0) {
    error.set("%s: boot wait %lld ns must be >= 0", p.variant->name, static_cast<long long>(p.boot_wait_ns));
    return false;
  }
  return true;
}

Lsm6dso::Lsm6dso(hal::RegisterDevice& device, const hal::MonotonicClock& clock, const Lsm6dsoParams& params)
    : RegisterDriver(device, clock, params.retry, lsm6dso_register_name),
      variant_(params.variant != nullptr ? params.variant : &kLsm6dsoVariants[0]),
      odr_hz_(params.odr_hz),
      period_ns_(0),
      acc_scale_(0.0),
      gyr_scale_(0.0) {
  if (!validate(params, error_)) {
    // Invalid parameters are a configuration error, not a chip fault: stay in fault, never retry.
    retry_.fault_retry_interval_ns = 0;
    enter_fault();
    return;
  }
  const reg::OdrEntry& odr = *find_odr(params.odr_hz);
  const AccelRange& acc = *find_accel_range(*variant_, params.accel_range_g);
  const GyroRange& gyr = *find_gyro_range(*variant_, params.gyro_range_dps);
  period_ns_ = static_cast<int64_t>(std::llround(1e9 / odr.rate_hz));
  acc_scale_ = acc.mg_per_lsb * 1e-3 * kStandardGravity_m_s2;
  gyr_scale_ = gyr.mdps_per_lsb * 1e-3 * kRadPerDeg;

  settings_ = lsm6dso_configuration(odr.code, acc.fs_code, gyr.fs_code);
  table_ = settings_;
  boot_done_ns_ = clock.now_ns() + params.boot_wait_ns;  // from power-up (construction), not from start()
}

bool Lsm6dso::start() {
  if (period_ns_ == 0) return false;  // invalid parameters; error_ says which
  const bool ok = run_init();
  last_edge_ns_ = clock_.now_ns();
  return ok;
}

// The reset sequence, one short step per call (issue 17):
//  0  user bank (FUNC_CFG_ACCESS = 0) and WHO_AM_I, retried with bounded back-off (a booting chip NACKs)
//  1  INT1_CTRL = 0: nothing routed to INT1, so the latched line can drop
//  2  read the outputs: clears the data-ready flags
//  3  check through the GPIO that INT1 is low (a reset with INT1 high may leave the chip I3C-only:
//     Linux drivers/iio/imu/st_lsm6dsx/st_lsm6dsx_core.c, st_lsm6dsx_reset_device())
//  4  CTRL9_XL.I3C_disable = 1 before the reset (it survives it: Zephyr lsm6dso.c, lsm6dso_init_chip())
//  5  SW_RESET (IF_INC kept)
//  6  poll SW_RESET until it self-clears
StepResult Lsm6dso::reset_step(int step, int64_t now_ns) {
  switch (step) {
    case 0:
      line_checks_ = 0;
      if (!write(reg::kFuncCfgAccess, reg::kFuncCfgUserBank)) return probe_retry(now_ns);
      return probe_step(reg::kWhoAmI, variant_->who_am_i, now_ns);
    case 1:
      return write(reg::kInt1Ctrl, 0x00) ? StepResult::next : StepResult::failed;
    case 2: {
      std::array<uint8_t, reg::kSampleBurstLength> raw{};
      return read_burst(reg::kSampleBurstStart, raw) ? StepResult::next : StepResult::failed;
    }
    case 3:
      if (int1_ == nullptr || !int1_->level()) return StepResult::next;
      if (++line_checks_ < 3) {
        std::array<uint8_t, reg::kSampleBurstLength> raw{};
        if (!read_burst(reg::kSampleBurstStart, raw)) return StepResult::failed;
        resume_after(now_ns, 100'000);
        return StepResult::repeat;
      }
      // Still high (a stuck latch or a short on the board): I3C_disable, set next, keeps the reset
      // safe; say so.
      ++counters_.int1_high_at_reset;
      error_.set("%s addr 0x%02x reg 0x%02x (%s): %s still high after INT1_CTRL = 0x00 and reading the outputs; "
                 "resetting with I3C disabled",
                 device_.bus_name(), device_.address(), reg::kInt1Ctrl, reg::register_name(reg::kInt1Ctrl),
                 int1_->name());
      return StepResult::next;
    case 4: {
      uint8_t ctrl9 = 0;
      if (!read(reg::kCtrl9Xl, ctrl9)) return StepResult::failed;
      return write(reg::kCtrl9Xl, static_cast<uint8_t>(ctrl9 | reg::kCtrl9I3cDisable)) ? StepResult::next
                                                                                        : StepResult::failed;
    }
    case 5:
      // SW_RESET restores the control registers; keep IF_INC so the read-back polls stay simple.
      if (!write(reg::kCtrl3C, static_cast<uint8_t>(reg::kCtrl3Default | reg::kCtrl3SwReset))) return StepResult::failed;
      resume_after(now_ns, retry_.reset_poll_interval_ns);
      return StepResult::next;
    default:
      return poll_bit_clear_step(reg::kCtrl3C, reg::kCtrl3SwReset, now_ns);
  }
}

void Lsm6dso::update_scale_check(const ImuReading& r) {
  if (scale_.state != ScaleCheck::State::pending) return;
  if (r.saturated || r.gyr_rad_s.norm() > kScaleCheckMaxGyro_rad_s) {
    still_count_ = 0;  // moving: start the window again
    still_sum_ = 0.0;
    return;
  }
  still_sum_ += r.acc_m_s2.norm();
  if (++still_count_ < kScaleCheckSamples) return;
  scale_.ratio = still_sum_ / (kScaleCheckSamples * kStandardGravity_m_s2);
  if (std::fabs(scale_.ratio - 1.0) <= kScaleCheckTolerance) {
    scale_.state = ScaleCheck::State::ok;
    return;
  }
  scale_.state = ScaleCheck::State::mismatch;
  ++counters_.scale_mismatches;
  error_.set("%s addr 0x%02x reg 0x%02x (%s): |acc| at rest reads %.2f g, expected 1 g: the chip is not the configured "
             "%s (LSM6DSO, LSM6DSOX and LSM6DSO32 share WHO_AM_I 0x6c; a DSO32 read as a DSO gives 0.5 g)",
             device_.bus_name(), device_.address(), reg::kCtrl1Xl, reg::register_name(reg::kCtrl1Xl), scale_.ratio,
             variant_->name);
}

void Lsm6dso::on_configured() {
  // A sample may have arrived while configuring: read it so that the latched line is low and the
  // next sample gives an edge.
  std::array<uint8_t, reg::kSampleBurstLength> raw{};
  read_burst(reg::kSampleBurstStart, raw);
  last_edge_ns_ = clock_.now_ns();
  rearms_without_edge_ = 0;
  release_line_ = false;
  scale_ = ScaleCheck{};
  still_count_ = 0;
  still_sum_ = 0.0;
}

void Lsm6dso::decode(std::span<const uint8_t, reg::kSampleBurstLength> raw, ImuReading& out) const {
  const int16_t temp = le16(&raw[0]);
  int16_t axes[6];
  bool saturated = false;
  for (int i = 0; i < 6; ++i) {
    axes[i] = le16(&raw[2 + 2 * i]);
    saturated = saturated || at_limit(axes[i]);
  }
  out.temp_c = static_cast<double>(temp) / reg::kTempLsbPerDegC + reg::kTempOffsetDegC;
  out.gyr_rad_s = Vec3(axes[0], axes[1], axes[2]) * gyr_scale_;
  out.acc_m_s2 = Vec3(axes[3], axes[4], axes[5]) * acc_scale_;
  out.saturated = saturated;
}

ReadStatus Lsm6dso::on_data_ready(int64_t edge_t_ns, ImuReading& out) {
  if (state_ != DriverState::read) return ReadStatus::not_ready;
  std::array<uint8_t, reg::kSampleBurstLength> raw{};
  if (!read_burst(reg::kSampleBurstStart, raw)) {
    // The failed read left the latched line high: service() reads again to release it.
    release_line_ = true;
    note_read_error();
    return ReadStatus::error;
  }
  note_read_ok();
  release_line_ = false;
  decode(raw, out);
  out.t_ns = edge_t_ns;
  out.sequence = counters_.samples++;
  if (out.saturated) ++counters_.saturated_samples;
  update_scale_check(out);
  last_edge_ns_ = clock_.now_ns();
  rearms_without_edge_ = 0;
  return ReadStatus::sample;
}

void Lsm6dso::watchdog(int64_t now_ns) {
  if (state_ != DriverState::read) return;
  if (now_ns - last_edge_ns_ <= static_cast<int64_t>(retry_.watchdog_periods) * period_ns_) return;
  if (rearms_without_edge_ >= retry_.watchdog_max_rearms) {
    error_.set("%s addr 0x%02x reg 0x%02x (%s): no data-ready edge for %d periods after %d re-arms; "
               "re-initialising",
               device_.bus_name(), device_.address(), reg::kInt1Ctrl, reg::register_name(reg::kInt1Ctrl),
               retry_.watchdog_periods * (rearms_without_edge_ + 1), rearms_without_edge_);
    rearms_without_edge_ = 0;
    last_edge_ns_ = now_ns;
    begin_reinit();
    return;
  }
  // A latched line that missed its edge stays high until the outputs are read: read them.
  std::array<uint8_t, reg::kSampleBurstLength> raw{};
  if (!read_burst(reg::kSampleBurstStart, raw)) note_read_error();
  ++counters_.watchdog_rearms;
  ++rearms_without_edge_;
  last_edge_ns_ = now_ns;
}

void Lsm6dso::service() {
  const int64_t now = clock_.now_ns();
  if (state_ == DriverState::read && release_line_) {
    std::array<uint8_t, reg::kSampleBurstLength> raw{};
    if (read_burst(reg::kSampleBurstStart, raw)) release_line_ = false;
    else note_read_error();
  }
  watchdog(now);
  service_common(now);
}

}  // namespace elbowcal::drivers
