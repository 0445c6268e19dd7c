#include "elbowcal/hal/linux_spi.hpp"

#include <fcntl.h>
#include <linux/spi/spidev.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "errno_text.hpp"

namespace elbowcal::hal {
namespace {

/// Chip select from ".../spidevB.C" (0 if the name does not follow that pattern).
uint8_t chip_select_from_path(const char* path) {
  const char* dot = std::strrchr(path, '.');
  if (dot == nullptr || dot[1] == '\0') return 0;
  char* end = nullptr;
  const long cs = std::strtol(dot + 1, &end, 10);
  return (end != nullptr && *end == '\0' && cs >= 0 && cs < 256) ? static_cast<uint8_t>(cs) : 0;
}

}  // namespace

std::unique_ptr<LinuxSpiDevice> LinuxSpiDevice::open(const char* path, ErrorText& error, const SpiOptions& options) {
  char buf[128];
  if (path == nullptr || path[0] == '\0') {
    error.set("spi: empty device path");
    return nullptr;
  }
  if (options.mode > 3) {
    error.set("%s: SPI mode %u is not 0..3", path, options.mode);
    return nullptr;
  }
  const int fd = ::open(path, O_RDWR | O_CLOEXEC);
  if (fd < 0) {
    const int err = errno;
    error.set("%s: open: %s", path, detail::errno_text(err, buf, sizeof buf));
    return nullptr;
  }
  uint8_t mode = options.mode;
  uint8_t bits = options.bits_per_word;
  uint32_t speed = options.speed_hz;
  const char* failed = nullptr;
  if (::ioctl(fd, SPI_IOC_WR_MODE, &mode) < 0) failed = "SPI_IOC_WR_MODE";
  else if (::ioctl(fd, SPI_IOC_WR_BITS_PER_WORD, &bits) < 0) failed = "SPI_IOC_WR_BITS_PER_WORD";
  else if (::ioctl(fd, SPI_IOC_WR_MAX_SPEED_HZ, &speed) < 0) failed = "SPI_IOC_WR_MAX_SPEED_HZ";
  if (failed != nullptr) {
    const int err = errno;
    error.set("%s: ioctl(%s): %s", path, failed, detail::errno_text(err, buf, sizeof buf));
    ::close(fd);
    return nullptr;
  }
  uint8_t mode_read = 0xFF;
  if (::ioctl(fd, SPI_IOC_RD_MODE, &mode_read) < 0 || (mode_read & 0x03) != options.mode) {
    error.set("%s: the controller did not accept SPI mode %u (reads back %u)", path, options.mode, mode_read & 0x03);
    ::close(fd);
    return nullptr;
  }
  return std::unique_ptr<LinuxSpiDevice>(new LinuxSpiDevice(fd, path, options));
}

LinuxSpiDevice::LinuxSpiDevice(int fd, const char* path, const SpiOptions& options)
    : fd_(fd), chip_select_(chip_select_from_path(path)), options_(options) {
  std::snprintf(path_, sizeof path_, "%s", path);
}

LinuxSpiDevice::~LinuxSpiDevice() {
  if (fd_ >= 0) ::close(fd_);
}

BusStatus LinuxSpiDevice::transfer(const uint8_t* tx, uint8_t* rx, std::size_t length) {
  spi_ioc_transfer message{};
  message.tx_buf = reinterpret_cast<uintptr_t>(tx);
  message.rx_buf = reinterpret_cast<uintptr_t>(rx);
  message.len = static_cast<uint32_t>(length);
  message.speed_hz = options_.speed_hz;
  message.bits_per_word = options_.bits_per_word;
  if (::ioctl(fd_, SPI_IOC_MESSAGE(1), &message) < 0) {
    const int err = errno;
    char buf[96];
    error_.set("SPI_IOC_MESSAGE: %s", detail::errno_text(err, buf, sizeof buf));
    return err == EINVAL ? BusStatus::invalid : BusStatus::io_error;
  }
  return BusStatus::ok;
}

BusStatus LinuxSpiDevice::write_register(uint8_t reg, uint8_t value) {
  error_.clear();
  if ((reg & options_.read_bit) != 0) {
    error_.set("write to sub-address 0x%02x: collides with the read bit 0x%02x", reg, options_.read_bit);
    return BusStatus::invalid;
  }
  const uint8_t tx[2] = {reg, value};
  uint8_t rx[2] = {};
  return transfer(tx, rx, 2);
}

BusStatus LinuxSpiDevice::read_registers(uint8_t reg, std::span<uint8_t> out) {
  error_.clear();
  if (out.empty() || out.size() > kMaxBurst) {
    error_.set("read of %zu bytes: length must be 1..%zu", out.size(), kMaxBurst);
    return BusStatus::invalid;
  }
  // Address byte with the read bit, then clock out the data in the same chip-select assertion.
  std::array<uint8_t, kMaxBurst + 1> tx{};
  std::array<uint8_t, kMaxBurst + 1> rx{};
  tx[0] = static_cast<uint8_t>(reg | options_.read_bit);
  const BusStatus status = transfer(tx.data(), rx.data(), out.size() + 1);
  if (status != BusStatus::ok) return status;
  std::memcpy(out.data(), rx.data() + 1, out.size());
  return BusStatus::ok;
}

}  // namespace elbowcal::hal
