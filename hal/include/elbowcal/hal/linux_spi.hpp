// spidev implementation of RegisterDevice: one SPI_IOC_MESSAGE per register access (address byte and
// data in one chip-select assertion), SPI mode 3 by default, read bit 0x80 on the address byte.
// SPI has no acknowledge: an absent chip reads as 0x00 or 0xff, so drivers must check WHO_AM_I.
#pragma once

#include <cstdint>
#include <memory>

#include "elbowcal/hal/bus.hpp"
#include "elbowcal/hal/error.hpp"

namespace elbowcal::hal {

struct SpiOptions {
  uint8_t mode = 3;                 ///< SPI mode (CPOL|CPHA); ST IMUs: 3 (or 0)
  uint32_t speed_hz = 8'000'000;    ///< clock [Hz]; LSM6DSO max 10 MHz, LIS3MDL max 10 MHz
  uint8_t read_bit = 0x80;          ///< OR-ed into the address byte for reads (ST/TDK convention)
  uint8_t bits_per_word = 8;        ///< word size [bits]
};

class LinuxSpiDevice final : public RegisterDevice {
 public:
  /// Opens path (e.g. "/dev/spidev0.0") and sets mode, speed and word size. nullptr on failure, with
  /// `error` naming the path and the errno text. address() reports the chip select from the name.
  static std::unique_ptr<LinuxSpiDevice> open(const char* path, ErrorText& error,
                                              const SpiOptions& options = {});
  ~LinuxSpiDevice() override;
  LinuxSpiDevice(const LinuxSpiDevice&) = delete;
  LinuxSpiDevice& operator=(const LinuxSpiDevice&) = delete;

  BusStatus write_register(uint8_t reg, uint8_t value) override;
  BusStatus read_registers(uint8_t reg, std::span<uint8_t> out) override;
  const char* bus_name() const override { return path_; }
  uint8_t address() const override { return chip_select_; }
  BusKind kind() const override { return BusKind::spi; }
  const char* last_error() const override { return error_.c_str(); }

 private:
  LinuxSpiDevice(int fd, const char* path, const SpiOptions& options);
  BusStatus transfer(const uint8_t* tx, uint8_t* rx, std::size_t length);
  int fd_;
  char path_[64] = {};
  uint8_t chip_select_ = 0;
  SpiOptions options_;
  ErrorText error_;
};

}  // namespace elbowcal::hal
