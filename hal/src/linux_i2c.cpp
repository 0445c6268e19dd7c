#include "elbowcal/hal/linux_i2c.hpp"

#include <fcntl.h>
#include <linux/i2c-dev.h>
#include <linux/i2c.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>

#include "errno_text.hpp"

namespace elbowcal::hal {
namespace {

// SMBus I2C-block transfers carry at most this many data bytes (I2C_SMBUS_BLOCK_MAX).
constexpr std::size_t kSmbusBlockMax = I2C_SMBUS_BLOCK_MAX;

int smbus_access(int fd, uint8_t read_write, uint8_t command, uint32_t size, i2c_smbus_data* data) {
  i2c_smbus_ioctl_data args{};
  args.read_write = read_write;
  args.command = command;
  args.size = size;
  args.data = data;
  return ::ioctl(fd, I2C_SMBUS, &args);
}

}  // namespace

std::unique_ptr<LinuxI2cDevice> LinuxI2cDevice::open(const char* path, uint8_t address, ErrorText& error,
                                                     Transport transport) {
  char buf[128];
  if (path == nullptr || path[0] == '\0') {
    error.set("i2c: empty device path");
    return nullptr;
  }
  if (address < 0x03 || address > 0x77) {
    error.set("%s addr 0x%02x: not a 7-bit I2C device address (0x03..0x77)", path, address);
    return nullptr;
  }
  const int fd = ::open(path, O_RDWR | O_CLOEXEC);
  if (fd < 0) {
    const int err = errno;
    error.set("%s: open: %s", path, detail::errno_text(err, buf, sizeof buf));
    return nullptr;
  }
  unsigned long funcs = 0;
  if (::ioctl(fd, I2C_FUNCS, &funcs) < 0) {
    const int err = errno;
    error.set("%s: ioctl(I2C_FUNCS): %s", path, detail::errno_text(err, buf, sizeof buf));
    ::close(fd);
    return nullptr;
  }
  const bool has_rdwr = (funcs & I2C_FUNC_I2C) != 0;
  const bool has_smbus_block =
      (funcs & I2C_FUNC_SMBUS_READ_I2C_BLOCK) != 0 && (funcs & I2C_FUNC_SMBUS_WRITE_BYTE_DATA) != 0;
  Transport chosen = transport;
  if (transport == Transport::automatic) chosen = has_rdwr ? Transport::i2c_rdwr : Transport::smbus_block;
  if ((chosen == Transport::i2c_rdwr && !has_rdwr) || (chosen == Transport::smbus_block && !has_smbus_block)) {
    error.set("%s: adapter supports neither %s (I2C_FUNCS = 0x%08lx)", path,
              chosen == Transport::i2c_rdwr ? "I2C_RDWR (I2C_FUNC_I2C)"
                                            : "SMBus I2C-block read + byte-data write",
              funcs);
    ::close(fd);
    return nullptr;
  }
  // The SMBus ioctls address the device set with I2C_SLAVE; EBUSY means a kernel driver owns it.
  if (chosen == Transport::smbus_block && ::ioctl(fd, I2C_SLAVE, static_cast<unsigned long>(address)) < 0) {
    const int err = errno;
    error.set("%s addr 0x%02x: ioctl(I2C_SLAVE): %s", path, address, detail::errno_text(err, buf, sizeof buf));
    ::close(fd);
    return nullptr;
  }
  return std::unique_ptr<LinuxI2cDevice>(new LinuxI2cDevice(fd, path, address, chosen));
}

LinuxI2cDevice::LinuxI2cDevice(int fd, const char* path, uint8_t address, Transport transport)
    : fd_(fd), address_(address), transport_(transport) {
  std::snprintf(path_, sizeof path_, "%s", path);
}

LinuxI2cDevice::~LinuxI2cDevice() {
  if (fd_ >= 0) ::close(fd_);
}

BusStatus LinuxI2cDevice::fail(const char* what, int err) {
  char buf[96];
  error_.set("%s: %s", what, detail::errno_text(err, buf, sizeof buf));
  // i2c-dev reports a missing acknowledge as ENXIO or EREMOTEIO depending on the adapter driver.
  if (err == ENXIO || err == EREMOTEIO) return BusStatus::nack;
  if (err == EINVAL || err == EBADF || err == EOPNOTSUPP) return BusStatus::invalid;
  return BusStatus::io_error;
}

BusStatus LinuxI2cDevice::write_register(uint8_t reg, uint8_t value) {
  error_.clear();
  if (transport_ == Transport::smbus_block) {
    i2c_smbus_data data{};
    data.byte = value;
    if (smbus_access(fd_, I2C_SMBUS_WRITE, reg, I2C_SMBUS_BYTE_DATA, &data) < 0)
      return fail("I2C_SMBUS write byte", errno);
    return BusStatus::ok;
  }
  uint8_t buffer[2] = {reg, value};
  i2c_msg message{};
  message.addr = address_;
  message.flags = 0;
  message.len = 2;
  message.buf = buffer;
  i2c_rdwr_ioctl_data transfer{&message, 1};
  if (::ioctl(fd_, I2C_RDWR, &transfer) < 0) return fail("I2C_RDWR write", errno);
  return BusStatus::ok;
}

BusStatus LinuxI2cDevice::read_registers(uint8_t reg, std::span<uint8_t> out) {
  error_.clear();
  if (out.empty() || out.size() > kMaxBurst) {
    error_.set("read of %zu bytes: length must be 1..%zu", out.size(), kMaxBurst);
    return BusStatus::invalid;
  }
  if (transport_ == Transport::smbus_block) {
    // Several block transfers if needed; assumes the chip's sub-address advances one per byte.
    std::size_t done = 0;
    while (done < out.size()) {
      const std::size_t chunk = std::min(out.size() - done, kSmbusBlockMax);
      i2c_smbus_data data{};
      data.block[0] = static_cast<uint8_t>(chunk);
      if (smbus_access(fd_, I2C_SMBUS_READ, static_cast<uint8_t>(reg + done), I2C_SMBUS_I2C_BLOCK_DATA, &data) < 0)
        return fail("I2C_SMBUS_I2C_BLOCK_DATA read", errno);
      if (data.block[0] < chunk) {
        error_.set("I2C_SMBUS_I2C_BLOCK_DATA read: %u of %zu bytes", data.block[0], chunk);
        return BusStatus::io_error;
      }
      std::memcpy(out.data() + done, &data.block[1], chunk);
      done += chunk;
    }
    return BusStatus::ok;
  }
  // Write the sub-address, repeated start, read: one I2C_RDWR with two messages.
  uint8_t sub_address = reg;
  i2c_msg messages[2]{};
  messages[0].addr = address_;
  messages[0].flags = 0;
  messages[0].len = 1;
  messages[0].buf = &sub_address;
  messages[1].addr = address_;
  messages[1].flags = I2C_M_RD;
  messages[1].len = static_cast<uint16_t>(out.size());
  messages[1].buf = out.data();
  i2c_rdwr_ioctl_data transfer{messages, 2};
  if (::ioctl(fd_, I2C_RDWR, &transfer) < 0) return fail("I2C_RDWR read", errno);
  return BusStatus::ok;
}

}  // namespace elbowcal::hal
