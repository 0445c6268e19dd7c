#include "elbowcal/drivers/models/lis3mdl_model.hpp"

#include <cmath>

namespace elbowcal::drivers::models {
namespace {

// Transcribed from DocID024204 independently of the driver's tables.
constexpr uint8_t kWho = 0x0F, kReg1 = 0x20, kReg2 = 0x21, kReg3 = 0x22, kReg4 = 0x23, kReg5 = 0x24,
                  kStatus = 0x27, kOut = 0x28, kIntCfg = 0x30;
constexpr uint8_t kSoftRst = 0x04, kReboot = 0x08, kBdu = 0x40, kBle = 0x02, kTempEn = 0x80, kFastOdr = 0x02;
constexpr uint8_t kZyxda = 0x08, kZyxor = 0x80;

int16_t quantise(double value, double per_lsb) {
  const double lsb = std::nearbyint(value / per_lsb);
  if (!(lsb < 32767.0)) return 32767;
  if (lsb < -32768.0) return -32768;
  return static_cast<int16_t>(lsb);
}

}  // namespace

Lis3mdlModel::Lis3mdlModel(const hal::MonotonicClock& clock, const Lis3mdlModelParams& params)
    : ChipModel(clock, params.bus), params_(params) {
  full_reset();
}

void Lis3mdlModel::load_defaults() {
  // Power-on values [DS Register mapping]: CTRL_REG1 0x10, CTRL_REG3 0x03 (power-down), INT_CFG 0xE8.
  regs_[kWho] = params_.who_am_i;
  regs_[kReg1] = 0x10;
  regs_[kReg3] = 0x03;
  regs_[kIntCfg] = 0xE8;
  latest_.fill(0);
  held_.fill(false);
  pending_.fill(false);
  read_low_.fill(false);
  read_high_.fill(false);
  update_odr();
}

void Lis3mdlModel::set_who_am_i(uint8_t value) {
  params_.who_am_i = value;
  regs_[kWho] = value;
}

bool Lis3mdlModel::writable(uint8_t reg) const {
  return (reg >= 0x05 && reg <= 0x0A) || (reg >= kReg1 && reg <= kReg5) || reg == kIntCfg || reg == 0x32 ||
         reg == 0x33;
}

void Lis3mdlModel::on_write(uint8_t reg, uint8_t value) {
  if (reg == kReg2 && (value & kSoftRst)) {
    // Configuration and user registers back to defaults; SOFT_RST reads 1 until done.
    full_reset();
    regs_[kReg2] = kSoftRst;
    reset_done_ns_ = clock_.now_ns() + params_.reset_duration_ns;
    on_software_reset();
    return;
  }
  regs_[reg] = static_cast<uint8_t>(value & ~(reg == kReg2 ? kReboot : 0));  // REBOOT completes at once
  if (reg == kReg1 || reg == kReg3) update_odr();
}

void Lis3mdlModel::on_time(int64_t now_ns) {
  if ((regs_[kReg2] & kSoftRst) && now_ns >= reset_done_ns_) regs_[kReg2] &= static_cast<uint8_t>(~kSoftRst);
}

void Lis3mdlModel::update_odr() {
  static constexpr double kFast[] = {1000.0, 560.0, 300.0, 155.0};  // by OM [DS RD CTRL_REG1 (20h)]
  static constexpr double kDo[] = {0.625, 1.25, 2.5, 5.0, 10.0, 20.0, 40.0, 80.0};
  const uint8_t md = regs_[kReg3] & 0x03;
  if (md == 0x02 || md == 0x03) {
    set_odr(0.0);
    return;
  }
  const uint8_t r1 = regs_[kReg1];
  set_odr((r1 & kFastOdr) ? kFast[(r1 >> 5) & 0x03] : kDo[(r1 >> 2) & 0x07]);
}

double Lis3mdlModel::uT_per_lsb() const {
  static constexpr double kLsbPerGauss[] = {6842.0, 3421.0, 2281.0, 1711.0};  // [DS Table 2]
  return 100.0 / kLsbPerGauss[(regs_[kReg2] >> 5) & 0x03];
}

void Lis3mdlModel::generate_sample(int64_t t_ns) {
  const Vec3 field = source_ != nullptr ? source_->field_uT_at(t_ns) : field_uT_;
  const bool saturate = saturate_count_ > 0;
  if (saturate) --saturate_count_;
  const double s = uT_per_lsb();
  for (int i = 0; i < 3; ++i) {
    latest_[i] = saturate ? (field[i] >= 0.0 ? int16_t{32767} : int16_t{-32768}) : quantise(field[i], s);
    pending_[i] = true;
  }
  if (regs_[kReg1] & kTempEn) {
    latest_[3] = quantise(temp_c_ - 25.0, 1.0 / 8.0);  // 8 LSB/degC
    pending_[3] = true;
  }
  // New data over unread data: overrun.
  if (regs_[kStatus] & kZyxda) regs_[kStatus] |= kZyxor;
  regs_[kStatus] |= static_cast<uint8_t>(kZyxda | 0x07);
  const bool bdu = (regs_[kReg5] & kBdu) != 0;
  for (int pair = 0; pair < 4; ++pair)
    if (pending_[pair] && !(bdu && held_[pair])) publish(pair);
  // Single-conversion mode: one sample, then power-down [DS RD CTRL_REG3 (22h)].
  if ((regs_[kReg3] & 0x03) == 0x01) {
    regs_[kReg3] |= 0x03;
    update_odr();
  }
}

void Lis3mdlModel::publish(int pair) {
  const auto raw = static_cast<uint16_t>(latest_[pair]);
  const auto lo = static_cast<uint8_t>(raw & 0xFF);
  const auto hi = static_cast<uint8_t>(raw >> 8);
  const bool msb_first = (regs_[kReg4] & kBle) != 0;
  regs_[kOut + 2 * pair] = msb_first ? hi : lo;
  regs_[kOut + 2 * pair + 1] = msb_first ? lo : hi;
  pending_[pair] = false;
}

uint8_t Lis3mdlModel::on_read(uint8_t reg) {
  if (reg >= kOut && reg < kOut + 8) {
    const int pair = (reg - kOut) / 2;
    if ((reg - kOut) % 2 == 0) read_low_[pair] = true;
    else read_high_[pair] = true;
    if (pair < 3) regs_[kStatus] &= static_cast<uint8_t>(~(kZyxda | kZyxor | 0x77));
  }
  return regs_[reg];
}

void Lis3mdlModel::on_read_done() {
  const bool bdu = (regs_[kReg5] & kBdu) != 0;
  for (int pair = 0; pair < 4; ++pair) {
    if (bdu) {
      if (read_high_[pair]) held_[pair] = false;
      else if (read_low_[pair]) held_[pair] = true;
      if (!held_[pair] && pending_[pair]) publish(pair);
    } else {
      held_[pair] = false;
    }
    read_low_[pair] = read_high_[pair] = false;
  }
}

bool Lis3mdlModel::decode_address(uint8_t sub_address, uint8_t& first, bool& increment) const {
  if (bus_.bus_kind == hal::BusKind::i2c) {
    first = sub_address & 0x7F;  // MSB: auto-increment [DS I2C serial interface]
    increment = (sub_address & 0x80) != 0;
    return true;
  }
  if (sub_address & 0x80) return false;  // the SPI bus adds RW itself
  first = sub_address & 0x3F;            // bit 0x40 = MS: auto-increment [DS SPI bus interface]
  increment = (sub_address & 0x40) != 0;
  return true;
}

uint8_t Lis3mdlModel::next_address(uint8_t reg) const {
  // Observed on the chip (ST community thread "LIS3MDL temperature reading issues"): a burst
  // through the outputs wraps from OUT_Z_H (0x2D) back to OUT_X_L (0x28).
  if (reg == 0x2D) return kOut;
  return static_cast<uint8_t>((reg + 1) & 0x7F);
}

bool Lis3mdlModel::data_ready_level() const { return (regs_[kStatus] & kZyxda) != 0; }

}  // namespace elbowcal::drivers::models
