// i2c-dev implementation of RegisterDevice. Register reads are one I2C_RDWR ioctl with two messages
// (write sub-address, repeated start, read), so no other master can slip in between. If the adapter
// lacks I2C_FUNC_I2C (I2C_FUNCS), it falls back to SMBus I2C-block transfers
// (I2C_SMBUS_I2C_BLOCK_DATA, at most 32 bytes per transfer, split into several transfers).
#pragma once

#include <cstdint>
#include <memory>

#include "elbowcal/hal/bus.hpp"
#include "elbowcal/hal/error.hpp"

namespace elbowcal::hal {

class LinuxI2cDevice final : public RegisterDevice {
 public:
  enum class Transport : uint8_t {
    automatic,     ///< I2C_RDWR if I2C_FUNC_I2C, else SMBus block
    i2c_rdwr,      ///< require I2C_RDWR (fails at open if unsupported)
    smbus_block,   ///< force SMBus I2C-block transfers
  };
  /// Opens path (e.g. "/dev/i2c-1") for the 7-bit address (0x03..0x77). nullptr on failure, with
  /// `error` naming the path, the address and the errno text.
  static std::unique_ptr<LinuxI2cDevice> open(const char* path, uint8_t address, ErrorText& error,
                                              Transport transport = Transport::automatic);
  ~LinuxI2cDevice() override;
  LinuxI2cDevice(const LinuxI2cDevice&) = delete;
  LinuxI2cDevice& operator=(const LinuxI2cDevice&) = delete;

  BusStatus write_register(uint8_t reg, uint8_t value) override;
  BusStatus read_registers(uint8_t reg, std::span<uint8_t> out) override;
  const char* bus_name() const override { return path_; }
  uint8_t address() const override { return address_; }
  BusKind kind() const override { return BusKind::i2c; }
  const char* last_error() const override { return error_.c_str(); }
  /// The transport chosen at open (never `automatic`).
  Transport transport() const { return transport_; }

 private:
  LinuxI2cDevice(int fd, const char* path, uint8_t address, Transport transport);
  BusStatus fail(const char* what, int err);
  int fd_;
  char path_[64] = {};
  uint8_t address_;
  Transport transport_;
  ErrorText error_;
};

}  // namespace elbowcal::hal
