#include "elbowcal/drivers/models/lsm6dso_model.hpp"

#include <algorithm>
#include <cmath>

namespace elbowcal::drivers::models {
namespace {

// Transcribed from DS12140 independently of the driver's tables (see the header).
constexpr uint8_t kPinCtrl = 0x02, kCounterBdr1 = 0x0B, kInt1 = 0x0D, kWho = 0x0F, kCtrl1 = 0x10, kCtrl2 = 0x11,
                  kCtrl3 = 0x12, kCtrl8 = 0x17, kCtrl9 = 0x18, kStatus = 0x1E, kOut = 0x20;
constexpr uint8_t kFuncCfgAccess = 0x01;
constexpr uint8_t kSwReset = 0x01, kIfInc = 0x04, kBdu = 0x40, kBoot = 0x80;
constexpr uint8_t kI3cDisable = 0x02;  // CTRL9_XL b1 [DS RD CTRL9_XL (18h)]
constexpr uint8_t kXlda = 0x01, kGda = 0x02, kTda = 0x04;
constexpr double kGravity = 9.80665;               // the datasheet's g
constexpr double kDegToRad = 3.14159265358979323846 / 180.0;

// ODR code 1..10 [DS RD CTRL1_XL (10h), CTRL2_G (11h): ODR tables], high-performance rates.
double odr_from_code(uint8_t code) {
  static constexpr double kRates[] = {0.0, 12.5, 26.0, 52.0, 104.0, 208.0, 416.0, 833.0, 1666.0, 3332.0, 6664.0};
  if (code <= 10) return kRates[code];
  return 0.0;  // 1.6 Hz (low-power only) and reserved codes: not emulated -> powered down
}

int16_t quantise(double value, double per_lsb) {
  const double lsb = std::nearbyint(value / per_lsb);
  if (!(lsb < 32767.0)) return 32767;  // also NaN -> +full scale
  if (lsb < -32768.0) return -32768;
  return static_cast<int16_t>(lsb);
}

}  // namespace

Lsm6dsoModel::Lsm6dsoModel(const hal::MonotonicClock& clock, const Lsm6dsoModelParams& params)
    : ChipModel(clock, params.bus), params_(params) {
  full_reset();
  boot_until_ns_ = clock.now_ns() + params_.power_on_boot_ns;
}

void Lsm6dsoModel::power_cycle() {
  advance();
  full_reset();
  other_bank_.fill(0);
  i3c_only_ = false;
  on_software_reset();  // a stuck (until_reset) latch is released by the power loss too
  boot_until_ns_ = clock_.now_ns() + params_.power_on_boot_ns;
  update_line(clock_.now_ns(), false);
}

const char* Lsm6dsoModel::unresponsive_reason(int64_t now_ns) const {
  if (i3c_only_) return "LSM6DSO model in I3C-only mode after a reset with INT1 high; power-cycle it";
  if (now_ns < boot_until_ns_) return "LSM6DSO model still booting after power-up";
  return nullptr;
}

void Lsm6dsoModel::software_reset(int64_t now_ns) {
  ++resets_;
  int1_high_at_reset_ = pin_high();
  if (int1_high_at_reset_) ++resets_int1_high_;
  ctrl9_at_reset_ = regs_[kCtrl9];
  if (int1_high_at_reset_ && (ctrl9_at_reset_ & kI3cDisable) == 0) i3c_only_ = true;
  // Control registers to their defaults; I3C_disable is kept (see the header), SW_RESET reads 1
  // until done.
  const uint8_t keep = static_cast<uint8_t>(regs_[kCtrl9] & kI3cDisable);
  full_reset();
  regs_[kCtrl9] = static_cast<uint8_t>(regs_[kCtrl9] | keep);
  regs_[kCtrl3] = static_cast<uint8_t>(kIfInc | kSwReset);
  reset_done_ns_ = now_ns + params_.reset_duration_ns;
  on_software_reset();
}

void Lsm6dsoModel::load_defaults() {
  // Power-on values [DS Registers address map]: PIN_CTRL 0x3F, CTRL3_C 0x04 (IF_INC), CTRL9_XL 0xE0, others 0.
  regs_[kPinCtrl] = 0x3F;
  regs_[kWho] = params_.who_am_i;
  regs_[kCtrl3] = kIfInc;
  regs_[kCtrl9] = 0xE0;
  latest_.fill(0);
  held_.fill(false);
  pending_.fill(false);
  read_low_.fill(false);
  read_high_.fill(false);
  sample_count_ = 0;
  update_odr();
}

void Lsm6dsoModel::set_who_am_i(uint8_t value) {
  params_.who_am_i = value;
  regs_[kWho] = value;
}

bool Lsm6dsoModel::writable(uint8_t reg) const {
  if (reg != kFuncCfgAccess && !user_bank()) return true;  // the other bank stores anything
  return reg == 0x01 || reg == 0x02 || (reg >= 0x07 && reg <= 0x0E) || (reg >= 0x10 && reg <= 0x19) ||
         (reg >= 0x56 && reg <= 0x5F) || (reg >= 0x73 && reg <= 0x75);
}

void Lsm6dsoModel::on_write(uint8_t reg, uint8_t value) {
  const int64_t now = clock_.now_ns();
  if (reg != kFuncCfgAccess && !user_bank()) {
    other_bank_[reg] = value;
    return;
  }
  if (reg == kCtrl3) {
    if (value & kSwReset) {
      software_reset(now);
      return;
    }
    if (value & kBoot) boot_done_ns_ = now + params_.boot_duration_ns;
    // SW_RESET in progress stays visible.
    regs_[kCtrl3] = static_cast<uint8_t>(value | (regs_[kCtrl3] & kSwReset));
    return;
  }
  regs_[reg] = value;
  if (reg == kCtrl1 || reg == kCtrl2) update_odr();
}

void Lsm6dsoModel::on_time(int64_t now_ns) {
  if ((regs_[kCtrl3] & kSwReset) && now_ns >= reset_done_ns_) regs_[kCtrl3] &= static_cast<uint8_t>(~kSwReset);
  if ((regs_[kCtrl3] & kBoot) && now_ns >= boot_done_ns_) regs_[kCtrl3] &= static_cast<uint8_t>(~kBoot);
}

void Lsm6dsoModel::update_odr() {
  const double xl = odr_from_code(static_cast<uint8_t>(regs_[kCtrl1] >> 4));
  const double g = odr_from_code(static_cast<uint8_t>(regs_[kCtrl2] >> 4));
  const double base = std::max(xl, g);
  // Both sensors run from one oscillator; rates are 12.5 Hz * 2^n, so the slower one updates on
  // every n-th tick of the faster.
  xl_divider_ = xl > 0.0 ? static_cast<uint64_t>(std::llround(base / xl)) : 0;
  g_divider_ = g > 0.0 ? static_cast<uint64_t>(std::llround(base / g)) : 0;
  set_odr(base);
}

double Lsm6dsoModel::accel_m_s2_per_lsb() const {
  const uint8_t fs = static_cast<uint8_t>((regs_[kCtrl1] >> 2) & 0x03);
  const bool fs_mode = (regs_[kCtrl8] & 0x02) != 0;
  double mg = 0.0;
  if (params_.lsm6dso32) {
    static constexpr double kMg32[] = {0.122, 0.976, 0.244, 0.488};  // +-4, 32, 8, 16 g
    mg = kMg32[fs];
  } else {
    static constexpr double kMg[] = {0.061, 0.488, 0.122, 0.244};  // +-2, 16, 4, 8 g
    mg = (fs == 1 && fs_mode) ? 0.061 : kMg[fs];                     // XL_FS_MODE: code 01 -> 2 g
  }
  return mg * 1e-3 * kGravity;
}

double Lsm6dsoModel::gyro_rad_s_per_lsb() const {
  const uint8_t c2 = regs_[kCtrl2];
  double mdps = 0.0;
  if (c2 & 0x02) {
    mdps = 4.375;  // FS_125
  } else {
    static constexpr double kMdps[] = {8.75, 17.5, 35.0, 70.0};  // 250, 500, 1000, 2000 dps
    mdps = kMdps[(c2 >> 2) & 0x03];
  }
  return mdps * 1e-3 * kDegToRad;
}

void Lsm6dsoModel::generate_sample(int64_t t_ns) {
  ++sample_count_;
  const ImuPhysical p = source_ != nullptr ? source_->imu_at(t_ns) : physical_;
  const bool saturate = saturate_count_ > 0;
  if (saturate) --saturate_count_;
  auto encode = [&](double v, double per_lsb) -> int16_t {
    if (saturate) return v >= 0.0 ? int16_t{32767} : int16_t{-32768};
    return quantise(v, per_lsb);
  };
  const bool xl_now = xl_divider_ > 0 && sample_count_ % xl_divider_ == 0;
  const bool g_now = g_divider_ > 0 && sample_count_ % g_divider_ == 0;
  uint8_t status = regs_[kStatus];
  latest_[0] = quantise(p.temp_c - 25.0, 1.0 / 256.0);  // 256 LSB/degC, 0 = 25 degC [DS Table 4]
  pending_[0] = true;
  status |= kTda;
  if (g_now) {
    const double s = gyro_rad_s_per_lsb();
    for (int i = 0; i < 3; ++i) {
      latest_[1 + i] = encode(p.gyr_rad_s[i], s);
      pending_[1 + i] = true;
    }
    status |= kGda;
  }
  if (xl_now) {
    const double s = accel_m_s2_per_lsb();
    for (int i = 0; i < 3; ++i) {
      latest_[4 + i] = encode(p.acc_m_s2[i], s);
      pending_[4 + i] = true;
    }
    status |= kXlda;
  }
  regs_[kStatus] = status;
  const bool bdu = (regs_[kCtrl3] & kBdu) != 0;
  for (int pair = 0; pair < 7; ++pair)
    if (pending_[pair] && !(bdu && held_[pair])) publish(pair);
}

void Lsm6dsoModel::publish(int pair) {
  const auto raw = static_cast<uint16_t>(latest_[pair]);
  regs_[kOut + 2 * pair] = static_cast<uint8_t>(raw & 0xFF);
  regs_[kOut + 2 * pair + 1] = static_cast<uint8_t>(raw >> 8);
  pending_[pair] = false;
}

uint8_t Lsm6dsoModel::on_read(uint8_t reg) {
  if (reg != kFuncCfgAccess && !user_bank()) return other_bank_[reg];
  if (reg >= kOut && reg < kOut + 14) {
    const int pair = (reg - kOut) / 2;
    if ((reg - kOut) % 2 == 0) read_low_[pair] = true;
    else read_high_[pair] = true;
    // Reading a sensor's outputs clears its data-available flag (and the latched DRDY).
    if (pair == 0) regs_[kStatus] &= static_cast<uint8_t>(~kTda);
    else if (pair <= 3) regs_[kStatus] &= static_cast<uint8_t>(~kGda);
    else regs_[kStatus] &= static_cast<uint8_t>(~kXlda);
  }
  return regs_[reg];
}

void Lsm6dsoModel::on_read_done() {
  const bool bdu = (regs_[kCtrl3] & kBdu) != 0;
  for (int pair = 0; pair < 7; ++pair) {
    if (bdu) {
      if (read_high_[pair]) held_[pair] = false;         // MSB read: the pair may update again
      else if (read_low_[pair]) held_[pair] = true;      // LSB only: hold until the MSB is read
      if (!held_[pair] && pending_[pair]) publish(pair);
    } else {
      held_[pair] = false;
    }
    read_low_[pair] = read_high_[pair] = false;
  }
}

bool Lsm6dsoModel::decode_address(uint8_t sub_address, uint8_t& first, bool& increment) const {
  if (sub_address > 0x7F) return false;
  first = sub_address;
  increment = (regs_[kCtrl3] & kIfInc) != 0;
  return true;
}

bool Lsm6dsoModel::data_ready_level() const {
  const uint8_t int1 = regs_[kInt1];
  const uint8_t status = regs_[kStatus];
  return ((int1 & 0x01) && (status & kXlda)) || ((int1 & 0x02) && (status & kGda));
}

bool Lsm6dsoModel::data_ready_pulsed() const { return (regs_[kCounterBdr1] & 0x80) != 0; }

}  // namespace elbowcal::drivers::models
