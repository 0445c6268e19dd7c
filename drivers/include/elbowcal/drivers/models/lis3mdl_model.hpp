// Register-level model of the ST LIS3MDL (DocID024204) behind hal::RegisterDevice.
// Emulated: WHO_AM_I; power-on defaults (power-down); SOFT_RST (configuration registers restored,
// bit self-clears) and REBOOT; OM/DO/FAST_ODR rates; MD continuous / single / power-down; FS
// sensitivity with quantisation and saturation; BDU; BLE; STATUS_REG ZYXDA/ZYXOR; sub-address
// auto-increment (I2C: bit 0x80; SPI: bit 0x40 — without it the same register repeats); the DRDY
// pin (high while new data is unread). Not emulated: interrupt generator, self-test, offsets.
#pragma once

#include <cstdint>

#include "elbowcal/drivers/models/chip_model.hpp"
#include "elbowcal/types.hpp"

namespace elbowcal::drivers::models {

class MagFieldSource {
 public:
  virtual ~MagFieldSource() = default;
  virtual Vec3 field_uT_at(int64_t t_ns) = 0;  ///< magnetic field in chip axes [uT]
};

struct Lis3mdlModelParams {
  ModelBusParams bus{"sim:lis3mdl", 0x1C, hal::BusKind::i2c, 0.0};
  uint8_t who_am_i = 0x3D;              ///< identity
  int64_t reset_duration_ns = 50'000;   ///< SOFT_RST busy time [ns] (model assumption)
};

class Lis3mdlModel final : public ChipModel {
 public:
  Lis3mdlModel(const hal::MonotonicClock& clock, const Lis3mdlModelParams& params = {});

  /// Field the following samples encode [uT] (default: 20, 0, -45 uT, roughly mid-Europe).
  void set_field_uT(const Vec3& field) { field_uT_ = field; }
  void set_motion_source(MagFieldSource* source) { source_ = source; }
  void set_temperature_c(double t) { temp_c_ = t; }
  void saturate_next_samples(int count) { saturate_count_ = count; }
  void set_who_am_i(uint8_t value);
  double uT_per_lsb() const;
  const std::array<int16_t, 4>& last_raw() const { return latest_; }

 private:
  void load_defaults() override;
  void on_write(uint8_t reg, uint8_t value) override;
  bool writable(uint8_t reg) const override;
  uint8_t on_read(uint8_t reg) override;
  void on_read_done() override;
  bool decode_address(uint8_t sub_address, uint8_t& first, bool& increment) const override;
  void generate_sample(int64_t t_ns) override;
  bool data_ready_level() const override;
  void on_time(int64_t now_ns) override;
  uint8_t next_address(uint8_t reg) const override;
  void update_odr();
  void publish(int pair);

  Lis3mdlModelParams params_;
  Vec3 field_uT_ = Vec3(20.0, 0.0, -45.0);
  double temp_c_ = 25.0;
  MagFieldSource* source_ = nullptr;
  int saturate_count_ = 0;
  int64_t reset_done_ns_ = 0;
  std::array<int16_t, 4> latest_{};   ///< x, y, z, temperature
  std::array<bool, 4> held_{};
  std::array<bool, 4> pending_{};
  std::array<bool, 4> read_low_{};
  std::array<bool, 4> read_high_{};
};

}  // namespace elbowcal::drivers::models
