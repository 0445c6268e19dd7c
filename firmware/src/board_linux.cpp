// The real board: i2c-dev or spidev buses, libgpiod lines, CLOCK_MONOTONIC and a timerfd tick.
#include "elbowcal/firmware/board.hpp"
#include "elbowcal/hal/clock.hpp"
#include "elbowcal/hal/linux_gpio.hpp"
#include "elbowcal/hal/linux_i2c.hpp"
#include "elbowcal/hal/linux_spi.hpp"

namespace elbowcal::firmware {

namespace {

std::unique_ptr<hal::RegisterDevice> open_bus(const Config& cfg, uint8_t i2c_address, const std::string& spi_device,
                                              hal::ErrorText& err) {
  if (cfg.bus_type == BusType::i2c) return hal::LinuxI2cDevice::open(cfg.i2c_device.c_str(), i2c_address, err);
  hal::SpiOptions spi;
  spi.speed_hz = cfg.spi_speed_hz;
  return hal::LinuxSpiDevice::open(spi_device.c_str(), err, spi);
}

bool open_imu(const Config& cfg, const ImuConfig& ic, const char* label, const hal::MonotonicClock& clock,
              ImuHardware& hw, std::string& error) {
  hal::ErrorText err;
  hw.label = label;
  hw.imu_bus = open_bus(cfg, ic.address, ic.spi_device, err);
  if (!hw.imu_bus) {
    error = std::string(label) + " LSM6DSO bus: " + err.c_str();
    return false;
  }
  drivers::Lsm6dsoParams imu_params;
  imu_params.variant = drivers::find_lsm6dso_variant(ic.variant);  // validated by the config
  hw.imu = std::make_unique<drivers::Lsm6dso>(*hw.imu_bus, clock, imu_params);
  hw.imu_mount = ic.imu_mount;
  hw.mag_mount = ic.mag_mount;
  if (ic.mag_enabled) {
    hw.mag_bus = open_bus(cfg, ic.mag_address, ic.mag_spi_device, err);
    if (!hw.mag_bus) {
      error = std::string(label) + " LIS3MDL bus: " + err.c_str();
      return false;
    }
    hw.mag = std::make_unique<drivers::Lis3mdl>(*hw.mag_bus, clock);
  }
  hal::GpioInputOptions opts;
  opts.edges = hal::EdgeKind::rising;
  opts.consumer = "elbowd-int1";
  auto line = hal::LinuxGpioInput::open(cfg.gpio_chip.c_str(), ic.int1_line, err, opts);
  if (!line) {
    error = std::string(label) + " INT1: " + err.c_str();
    return false;
  }
  hw.owned_data_ready = std::move(line);
  hw.data_ready = hw.owned_data_ready.get();
  return true;
}

}  // namespace

bool open_linux_board(const Config& cfg, Board& board, std::string& error) {
  board.kind = "linux";
  board.clock = std::make_unique<hal::SystemClock>();
  if (!open_imu(cfg, cfg.upper, "upper", *board.clock, board.upper, error)) return false;
  if (!open_imu(cfg, cfg.fore, "fore", *board.clock, board.fore, error)) return false;
  hal::ErrorText err;
  if (cfg.button_line >= 0) {
    hal::GpioInputOptions opts;
    opts.edges = hal::EdgeKind::both;
    opts.bias = cfg.button_active_low ? hal::Bias::pull_up : hal::Bias::pull_down;
    opts.active_low = cfg.button_active_low;
    opts.consumer = "elbowd-button";
    board.button = hal::LinuxGpioInput::open(cfg.gpio_chip.c_str(), static_cast<unsigned>(cfg.button_line), err, opts);
    if (!board.button) {
      error = std::string("button: ") + err.c_str();
      return false;
    }
  }
  if (cfg.led_line >= 0) {
    board.led = hal::LinuxGpioOutput::open(cfg.gpio_chip.c_str(), static_cast<unsigned>(cfg.led_line), false, err,
                                           "elbowd-led", cfg.led_active_low);
    if (!board.led) {
      error = std::string("LED: ") + err.c_str();
      return false;
    }
  }
  // First tick 250 ms from now: the chips are configured by then.
  board.first_tick_ns = board.clock->now_ns() + 250'000'000;
  auto timer = hal::TimerFdPeriodicTimer::open(kTickPeriodNs, board.first_tick_ns, err);
  if (!timer) {
    error = std::string("tick timer: ") + err.c_str();
    return false;
  }
  board.timer = std::move(timer);
  return true;
}

}  // namespace elbowcal::firmware
