// Register-level model of the ST LSM6DSO/LSM6DSOX (DS12140) behind hal::RegisterDevice.
// Emulated: WHO_AM_I; power-on defaults; SW_RESET (defaults restored, bit self-clears after
// reset_duration_ns); BOOT (self-clears); ODR_XL/ODR_G (sample schedule with drift); FS_XL (with
// CTRL8_XL XL_FS_MODE), FS_G/FS_125 (sensitivity used when encoding, quantisation, saturation at
// +-32767/-32768); BDU (a pair is not updated between reading its LSB and its MSB); IF_INC
// (auto-increment, else the same register repeats); STATUS_REG XLDA/GDA/TDA cleared by reading the
// outputs; INT1 data-ready (DRDY_XL/DRDY_G) latched or pulsed (COUNTER_BDR_REG1 b7).
// Not emulated: FIFO, embedded functions, filters, self-test, OIS, sensor hub (they read as 0).
// Sensitivities are transcribed from the datasheet independently of the driver's tables, so a typo
// in either shows up in the tests.
#pragma once

#include <cstdint>

#include "elbowcal/drivers/models/chip_model.hpp"
#include "elbowcal/types.hpp"

namespace elbowcal::drivers::models {

/// The physical input the next sample encodes, in the chip's axes.
struct ImuPhysical {
  Vec3 gyr_rad_s = Vec3::Zero();                 ///< angular rate [rad/s]
  Vec3 acc_m_s2 = Vec3(0.0, 0.0, 9.80665);       ///< specific force [m/s^2]; default: flat at rest
  double temp_c = 25.0;                          ///< die temperature [degC]
};

/// Optional back door driven by a simulator: queried once per sample with the sample's time.
class ImuMotionSource {
 public:
  virtual ~ImuMotionSource() = default;
  virtual ImuPhysical imu_at(int64_t t_ns) = 0;
};

struct Lsm6dsoModelParams {
  ModelBusParams bus{"sim:lsm6dso", 0x6A, hal::BusKind::i2c, 0.0};
  uint8_t who_am_i = 0x6C;              ///< identity (wrong-WHO_AM_I fault: anything else)
  bool lsm6dso32 = false;               ///< LSM6DSO32 full scales (+-4..32 g) instead of +-2..16 g
  int64_t reset_duration_ns = 50'000;   ///< SW_RESET busy time [ns] (model assumption)
  int64_t boot_duration_ns = 10'000'000;  ///< BOOT busy time [ns] (model assumption)
};

class Lsm6dsoModel final : public ChipModel {
 public:
  Lsm6dsoModel(const hal::MonotonicClock& clock, const Lsm6dsoModelParams& params = {});

  // --- back door ---
  /// The physical values that the following samples encode (until changed).
  void set_physical(const ImuPhysical& physical) { physical_ = physical; }
  /// Query `source` for every sample instead (nullptr: use set_physical's values).
  void set_motion_source(ImuMotionSource* source) { source_ = source; }
  /// The next `count` samples read full scale on every axis (+32767, sign of the input).
  void saturate_next_samples(int count) { saturate_count_ = count; }
  /// Change the identity (survives resets).
  void set_who_am_i(uint8_t value);

  // --- inspection ---
  /// Sensitivities of the current configuration [SI unit per LSB].
  double accel_m_s2_per_lsb() const;
  double gyro_rad_s_per_lsb() const;
  /// Raw codes of the last generated sample: temp, gyro x/y/z, accel x/y/z.
  const std::array<int16_t, 7>& last_raw() const { return latest_; }

 private:
  void load_defaults() override;
  void on_write(uint8_t reg, uint8_t value) override;
  bool writable(uint8_t reg) const override;
  uint8_t on_read(uint8_t reg) override;
  void on_read_done() override;
  bool decode_address(uint8_t sub_address, uint8_t& first, bool& increment) const override;
  void generate_sample(int64_t t_ns) override;
  bool data_ready_level() const override;
  bool data_ready_pulsed() const override;
  void on_time(int64_t now_ns) override;
  void update_odr();
  void publish(int pair);

  Lsm6dsoModelParams params_;
  ImuPhysical physical_;
  ImuMotionSource* source_ = nullptr;
  int saturate_count_ = 0;
  int64_t reset_done_ns_ = 0;
  int64_t boot_done_ns_ = 0;
  uint64_t xl_divider_ = 1;  ///< accel updates every n-th tick when ODR_XL < ODR_G
  uint64_t g_divider_ = 1;
  uint64_t sample_count_ = 0;
  std::array<int16_t, 7> latest_{};       ///< newest sample per output pair (0x20 + 2 i)
  std::array<bool, 7> held_{};            ///< BDU: LSB read, MSB not yet
  std::array<bool, 7> pending_{};         ///< a newer sample waits for the hold to end
  std::array<bool, 7> read_low_{};        ///< this transaction read the pair's LSB
  std::array<bool, 7> read_high_{};       ///< ... and its MSB
};

}  // namespace elbowcal::drivers::models
