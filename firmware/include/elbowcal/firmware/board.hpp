// The hardware elbowd drives, behind hal/ and drivers/ interfaces: two IMUs (LSM6DSO + optional
// LIS3MDL each, with the LSM6DSO's INT1 data-ready line), the tick timer, the clock, the button and
// the LED. Two builders: the Linux board from the config (i2c-dev/spidev, libgpiod, timerfd) and the
// simulated board (register-level chip models fed by sim::ArmSimulator, on a scaled clock). The
// daemon cannot tell them apart: drivers, burst reads, ring, pairing, tracker and outputs are the same.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "elbowcal/drivers/lis3mdl.hpp"
#include "elbowcal/drivers/models/chip_model.hpp"
#include "elbowcal/drivers/lsm6dso.hpp"
#include "elbowcal/firmware/config.hpp"
#include "elbowcal/hal/bus.hpp"
#include "elbowcal/hal/gpio.hpp"

namespace elbowcal::sim {
class ArmSimulator;
}

namespace elbowcal::firmware {

/// One IMU: its buses, drivers and data-ready line. Owned by the Board; used by the acquisition
/// thread only (drivers, buses and simulated lines are single-threaded).
struct ImuHardware {
  const char* label = "";                           ///< "upper" (IMU1) or "fore" (IMU2)
  std::unique_ptr<hal::RegisterDevice> imu_bus;     ///< the LSM6DSO's bus
  std::unique_ptr<hal::RegisterDevice> mag_bus;     ///< the LIS3MDL's bus (nullptr: 6D)
  std::unique_ptr<drivers::Lsm6dso> imu;
  std::unique_ptr<drivers::Lis3mdl> mag;            ///< nullptr: 6D
  hal::EdgeEventSource* data_ready = nullptr;       ///< INT1 line (owned below or by a chip model)
  std::unique_ptr<hal::EdgeEventSource> owned_data_ready;
  Mat3 imu_mount = Mat3::Identity();                ///< v_board = M v_chip for gyro and accelerometer
  Mat3 mag_mount = Mat3::Identity();                ///< v_board = M v_chip for the magnetometer
};

struct Board {
  const char* kind = "";                            ///< "linux" or "simulated"
  std::unique_ptr<hal::MonotonicClock> clock;       ///< time base of edges and ticks
  std::shared_ptr<void> simulation;                 ///< simulated board: models and simulator; declared
                                                    ///< before the drivers so it is destroyed after them
  std::unique_ptr<hal::PeriodicTimer> timer;        ///< the 100 Hz tick
  int64_t first_tick_ns = 0;                        ///< the timer's first expiry (clock time) [ns]
  ImuHardware upper;                                ///< IMU1, upper arm
  ImuHardware fore;                                 ///< IMU2, forearm
  std::unique_ptr<hal::EdgeEventSource> button;     ///< zero-pose button (nullptr: none)
  std::unique_ptr<hal::DigitalOutput> led;          ///< status LED (nullptr: none)
  double sim_origin_s = 0.0;                        ///< simulated board: clock time of simulator t = 0 [s]
  /// Simulated board: the LSM6DSO models of IMU1/IMU2 (fault injection in tests), else nullptr.
  drivers::models::ChipModel* sim_imu_model[2] = {nullptr, nullptr};
  /// Simulated board: the simulator (truth for tests), else nullptr.
  const sim::ArmSimulator* sim_arm = nullptr;
};

/// Tick period [ns]: 100 Hz.
inline constexpr int64_t kTickPeriodNs = 10'000'000;

/// Opens the real hardware named in the config. False with `error` naming the device on failure.
bool open_linux_board(const Config& config, Board& board, std::string& error);

struct SimulationOptions {
  uint64_t seed = 1;          ///< simulator and chip-model randomness
  double speed = 1.0;         ///< simulated seconds per wall second (> 0)
  double max_drift_ppm = 2000.0;  ///< each chip's clock error uniform in +-this [ppm]
  bool manual_clock = false;  ///< tests: a hal::ManualClock (time moves only through sleeps) instead
                              ///< of the ScaledClock; only for single-threaded use
  /// How the simulated LIS3MDLs really sit on the board (v_board = M v_chip; --sim-mag-mount): the
  /// config's mag_mount must match it for the field to reach the tracker in the IMU's axes.
  Mat3 mag_chip_mount = Mat3::Identity();
  /// The simulated sensors wobble on their segments (soft tissue; sim::SoftTissueParams) with this
  /// RMS angle per axis [deg] at 10 Hz (--sim-soft-tissue-deg), default 0: rigid.
  double soft_tissue_deg = 0.0;
  /// LSM6DSO power-on boot time of the models [ns] (models::kLsm6dsoPowerOnBootNs).
  int64_t imu_boot_ns = 10'000'000;
  /// The chip really fitted ("LSM6DSO32" gives the models the DSO32's scales); nullptr: the
  /// config's imu.*.variant. Tests of the variant check set it differently from the config.
  const char* imu_chip_variant = nullptr;
};

/// Builds the simulated board: chip models on simulated buses, fed by sim::ArmSimulator through their
/// back door, on a ScaledClock; the config selects 6D/9D, addresses and the arm side.
bool open_simulated_board(const Config& config, const SimulationOptions& options, Board& board, std::string& error);

}  // namespace elbowcal::firmware
