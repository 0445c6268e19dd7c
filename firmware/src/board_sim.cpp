// The simulated board for `elbowd --simulate`: LSM6DSO and LIS3MDL register-level models on
// simulated buses, each with its own drifting clock, fed through their back door by
// sim::ArmSimulator's noise-free physical values plus the simulator's sensor error model, all on a
// ScaledClock (simulated time runs `speed` times faster than real time). The drivers and everything
// after them are the real ones.
#include <random>

#include "elbowcal/drivers/models/lis3mdl_model.hpp"
#include "elbowcal/drivers/models/lsm6dso_model.hpp"
#include "elbowcal/firmware/board.hpp"
#include "elbowcal/hal/clock.hpp"
#include "elbowcal/sim/arm_simulator.hpp"
#include "elbowcal/sim/random.hpp"

namespace elbowcal::firmware {

namespace {

using drivers::models::ImuPhysical;

/// The back door of one IMU's chips: the simulator's truth at the chip's sample instant plus the
/// simulator's error model (bias, white noise). Called by the models on the acquisition thread only.
class SimulatedMotion final : public drivers::models::ImuMotionSource, public drivers::models::MagFieldSource {
 public:
  SimulatedMotion(const sim::ArmSimulator& simulator, sim::Sensor sensor, int64_t origin_ns, uint64_t seed,
                  const Mat3& mag_chip_mount)
      : sim_(simulator),
        board_to_mag_chip_(mag_chip_mount.transpose()),
        sensor_(sensor),
        origin_ns_(origin_ns),
        imu_noise_(simulator.params().noise, sim::mix_seed(seed, sensor == sim::Sensor::upper ? 101 : 102)),
        mag_noise_(simulator.params().noise, sim::mix_seed(seed, sensor == sim::Sensor::upper ? 201 : 202)) {}

  ImuPhysical imu_at(int64_t t_ns) override {
    const sim::SensorTruth truth = truth_at(t_ns);
    const double dt = last_imu_ns_ == 0 ? 0.0 : static_cast<double>(t_ns - last_imu_ns_) * 1e-9;
    last_imu_ns_ = t_ns;
    const ImuSample noisy = imu_noise_.apply(truth.gyr_rad_s, truth.acc_m_s2, Vec3::Zero(), false, dt);
    ImuPhysical p;
    p.gyr_rad_s = noisy.gyr_rad_s;
    p.acc_m_s2 = noisy.acc_m_s2;
    return p;
  }
  Vec3 field_uT_at(int64_t t_ns) override {
    const sim::SensorTruth truth = truth_at(t_ns);
    // The simulator's field is in the IMU's (board) axes; the chip sees it in its own.
    return board_to_mag_chip_ * mag_noise_.apply(Vec3::Zero(), Vec3::Zero(), truth.mag_uT, true, 0.0).mag;
  }

 private:
  sim::SensorTruth truth_at(int64_t t_ns) const {
    const sim::PhysicalState s = sim_.physical_at(static_cast<double>(t_ns - origin_ns_) * 1e-9);
    return sensor_ == sim::Sensor::upper ? s.upper : s.fore;
  }
  const sim::ArmSimulator& sim_;
  Mat3 board_to_mag_chip_;
  sim::Sensor sensor_;
  int64_t origin_ns_;
  sim::ImuNoise imu_noise_;
  sim::ImuNoise mag_noise_;
  int64_t last_imu_ns_ = 0;
};

/// The status LED of the simulated board: remembers its level and counts changes.
class SimulatedLed final : public hal::DigitalOutput {
 public:
  bool set(bool on) override {
    if (on != on_) ++changes_;
    on_ = on;
    return true;
  }
 private:
  bool on_ = false;
  uint64_t changes_ = 0;
};

struct Simulation {
  explicit Simulation(const sim::SimParams& params) : simulator(params) {}
  sim::ArmSimulator simulator;
  std::unique_ptr<SimulatedMotion> motion[2];
  std::unique_ptr<drivers::models::Lsm6dsoModel> imu_model[2];
  std::unique_ptr<drivers::models::Lis3mdlModel> mag_model[2];
};

}  // namespace

bool open_simulated_board(const Config& cfg, const SimulationOptions& options, Board& board, std::string& error) {
  if (!(options.speed > 0.0) || options.speed > 1000.0) {
    error = "--speed must be in (0, 1000]";
    return false;
  }
  board.kind = "simulated";
  // Simulated CLOCK_MONOTONIC starts at 1 s, like a freshly booted board.
  if (options.manual_clock) {
    board.clock = std::make_unique<hal::ManualClock>(1'000'000'000);
  } else {
    board.clock = std::make_unique<hal::ScaledClock>(options.speed, 1'000'000'000);
  }
  const hal::MonotonicClock& clk = *board.clock;

  sim::SimParams params;
  params.seed = options.seed;
  params.duration_s = 1e6;  // physical_at is used, not next(): no end
  params.side = cfg.side;
  params.mag_enabled = cfg.upper.mag_enabled || cfg.fore.mag_enabled;
  params.soft_tissue.amplitude_deg = options.soft_tissue_deg;
  const std::string why = sim::validate(params);
  if (!why.empty()) {
    error = "simulator: " + why;
    return false;
  }
  auto simulation = std::make_shared<Simulation>(params);

  board.first_tick_ns = clk.now_ns() + 250'000'000;
  // Simulator time 0 is the first tick's resampling instant, so the raw log's t matches the
  // simulator's time line (to the tick step's 5e-10 relative rounding).
  const int64_t origin_ns = board.first_tick_ns - cfg.pairing_delay_ms * 1'000'000;
  board.sim_origin_s = static_cast<double>(origin_ns) * 1e-9;

  std::mt19937_64 drift_rng(sim::mix_seed(options.seed, 7));
  std::uniform_real_distribution<double> drift(-options.max_drift_ppm, options.max_drift_ppm);
  const ImuConfig* imu_cfg[2] = {&cfg.upper, &cfg.fore};
  ImuHardware* hw[2] = {&board.upper, &board.fore};
  const char* labels[2] = {"upper", "fore"};
  const char* imu_bus_names[2] = {"sim:upper-lsm6dso", "sim:fore-lsm6dso"};
  const char* mag_bus_names[2] = {"sim:upper-lis3mdl", "sim:fore-lis3mdl"};
  for (int i = 0; i < 2; ++i) {
    const hal::BusKind kind = cfg.bus_type == BusType::i2c ? hal::BusKind::i2c : hal::BusKind::spi;
    simulation->motion[i] = std::make_unique<SimulatedMotion>(
        simulation->simulator, i == 0 ? sim::Sensor::upper : sim::Sensor::fore, origin_ns, options.seed,
        options.mag_chip_mount);
    drivers::models::Lsm6dsoModelParams imu_params;
    imu_params.bus = {imu_bus_names[i], imu_cfg[i]->address, kind, drift(drift_rng)};
    imu_params.power_on_boot_ns = options.imu_boot_ns;  // the chips power up with the board
    const std::string chip = options.imu_chip_variant != nullptr ? options.imu_chip_variant : imu_cfg[i]->variant;
    imu_params.lsm6dso32 = chip == "LSM6DSO32";
    simulation->imu_model[i] = std::make_unique<drivers::models::Lsm6dsoModel>(clk, imu_params);
    simulation->imu_model[i]->set_motion_source(simulation->motion[i].get());
    hw[i]->label = labels[i];
    drivers::Lsm6dsoParams driver_params;
    driver_params.variant = drivers::find_lsm6dso_variant(imu_cfg[i]->variant);
    hw[i]->imu = std::make_unique<drivers::Lsm6dso>(*simulation->imu_model[i], clk, driver_params);
    hw[i]->imu_mount = imu_cfg[i]->imu_mount;
    hw[i]->mag_mount = imu_cfg[i]->mag_mount;
    hw[i]->data_ready = &simulation->imu_model[i]->data_ready_line();
    board.sim_imu_model[i] = simulation->imu_model[i].get();
    if (imu_cfg[i]->mag_enabled) {
      drivers::models::Lis3mdlModelParams mag_params;
      mag_params.bus = {mag_bus_names[i], imu_cfg[i]->mag_address, kind, drift(drift_rng)};
      simulation->mag_model[i] = std::make_unique<drivers::models::Lis3mdlModel>(clk, mag_params);
      simulation->mag_model[i]->set_motion_source(simulation->motion[i].get());
      hw[i]->mag = std::make_unique<drivers::Lis3mdl>(*simulation->mag_model[i], clk);
    }
  }
  board.led = std::make_unique<SimulatedLed>();
  board.timer = std::make_unique<hal::ClockPeriodicTimer>(clk, kTickPeriodNs, board.first_tick_ns);
  board.sim_arm = &simulation->simulator;
  board.simulation = simulation;
  return true;
}

}  // namespace elbowcal::firmware
