// The Linux implementations: errors that name the device and carry errno text (testable anywhere),
// real /dev/i2c-*, /dev/spidev*, /dev/gpiochip* (skipped when absent), and wait_any_edge over
// file-descriptor lines (a pipe stands in for the GPIO event fd) and simulated lines.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "elbowcal/hal/clock.hpp"
#include "elbowcal/hal/linux_gpio.hpp"
#include "elbowcal/hal/linux_i2c.hpp"
#include "elbowcal/hal/linux_spi.hpp"
#include "test_emulator.hpp"

namespace hal = elbowcal::hal;

namespace {

bool contains(const char* text, const std::string& part) { return std::string(text).find(part) != std::string::npos; }

std::vector<std::string> devices(const std::string& prefix) {
  std::vector<std::string> out;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator("/dev", ec)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind(prefix, 0) == 0) out.push_back(entry.path().string());
  }
  return out;
}

}  // namespace

TEST(HalI2c, MissingDeviceNamesPathAndErrno) {
  hal::ErrorText error;
  EXPECT_EQ(hal::LinuxI2cDevice::open("/dev/i2c-nonexistent-77", 0x6A, error), nullptr);
  EXPECT_TRUE(contains(error.c_str(), "/dev/i2c-nonexistent-77")) << error.c_str();
  EXPECT_TRUE(contains(error.c_str(), "No such file or directory")) << error.c_str();
}

TEST(HalI2c, NotAnI2cAdapterFailsAtI2cFuncs) {
  hal::ErrorText error;
  EXPECT_EQ(hal::LinuxI2cDevice::open("/dev/null", 0x6A, error), nullptr);
  // The whole message: the path, the failing call and the errno text, nothing else. The kernel
  // answers ENOTTY for I2C_FUNCS on a character device that is not an I2C adapter. qemu-user
  // (cross builds) does not translate I2C_FUNCS and answers ENOSYS itself, before the kernel sees it:
  // under the emulator that text is the right one (docs/cross.md).
  const std::string expected = std::string("/dev/null: ioctl(I2C_FUNCS): ") + std::strerror(ENOTTY);
  if (elbowcal::test::under_emulator()) {
    const std::string emulated = std::string("/dev/null: ioctl(I2C_FUNCS): ") + std::strerror(ENOSYS);
    EXPECT_TRUE(error.c_str() == expected || error.c_str() == emulated) << error.c_str();
  } else {
    EXPECT_EQ(std::string(error.c_str()), expected);
  }
}

TEST(HalI2c, RejectsReservedAddresses) {
  hal::ErrorText error;
  EXPECT_EQ(hal::LinuxI2cDevice::open("/dev/null", 0x78, error), nullptr);
  EXPECT_TRUE(contains(error.c_str(), "addr 0x78: not a 7-bit I2C device address")) << error.c_str();
  EXPECT_EQ(hal::LinuxI2cDevice::open("/dev/null", 0x00, error), nullptr);
}

TEST(HalI2c, RealAdapter) {
  const auto adapters = devices("i2c-");
  if (adapters.empty()) GTEST_SKIP() << "no /dev/i2c-* on this machine";
  for (const std::string& path : adapters) {
    hal::ErrorText error;
    // 0x6A: LSM6DSO with SA0 low. Opening needs I2C_FUNCS to work; a read may NACK if no chip.
    auto dev = hal::LinuxI2cDevice::open(path.c_str(), 0x6A, error);
    if (dev == nullptr) {
      EXPECT_TRUE(contains(error.c_str(), path)) << error.c_str();
      continue;
    }
    EXPECT_STREQ(dev->bus_name(), path.c_str());
    EXPECT_NE(dev->transport(), hal::LinuxI2cDevice::Transport::automatic);
    uint8_t who = 0;
    const hal::BusStatus st = dev->read_register(0x0F, who);
    if (st != hal::BusStatus::ok) {
      EXPECT_STRNE(dev->last_error(), "") << "a failed transfer must say why";
    }
  }
}

TEST(HalSpi, MissingDeviceNamesPathAndErrno) {
  hal::ErrorText error;
  EXPECT_EQ(hal::LinuxSpiDevice::open("/dev/spidev9.9-nonexistent", error), nullptr);
  EXPECT_TRUE(contains(error.c_str(), "/dev/spidev9.9-nonexistent: open: No such file or directory")) << error.c_str();
}

TEST(HalSpi, NotASpiDeviceFailsAtModeIoctl) {
  hal::ErrorText error;
  EXPECT_EQ(hal::LinuxSpiDevice::open("/dev/null", error), nullptr);
  EXPECT_TRUE(contains(error.c_str(), "/dev/null: ioctl(SPI_IOC_WR_MODE)")) << error.c_str();
  hal::SpiOptions bad;
  bad.mode = 4;
  EXPECT_EQ(hal::LinuxSpiDevice::open("/dev/null", error, bad), nullptr);
  EXPECT_TRUE(contains(error.c_str(), "SPI mode 4 is not 0..3")) << error.c_str();
}

TEST(HalSpi, RealDevice) {
  const auto nodes = devices("spidev");
  if (nodes.empty()) GTEST_SKIP() << "no /dev/spidev* on this machine";
  for (const std::string& path : nodes) {
    hal::ErrorText error;
    auto dev = hal::LinuxSpiDevice::open(path.c_str(), error);
    if (dev == nullptr) {
      EXPECT_TRUE(contains(error.c_str(), path)) << error.c_str();
      continue;
    }
    uint8_t who = 0;
    EXPECT_EQ(dev->read_register(0x0F, who), hal::BusStatus::ok) << dev->last_error();
    // Writes must not carry the read bit.
    EXPECT_EQ(dev->write_register(0x8F, 0), hal::BusStatus::invalid);
  }
}

#ifndef ELBOWCAL_GPIOD_API
#error "host_tests/CMakeLists.txt passes the hal's ELBOWCAL_GPIOD_API to this test"
#endif
TEST(HalGpio, ApiVersionMatchesTheBuild) {
  // The libgpiod API that CMake chose from the installed version (hal/CMakeLists.txt) is the one
  // the library was compiled and linked with.
  EXPECT_EQ(hal::libgpiod_api(), ELBOWCAL_GPIOD_API);
}

TEST(HalGpio, MissingChipNamesChipLineAndErrno) {
  hal::ErrorText error;
  EXPECT_EQ(hal::LinuxGpioInput::open("/dev/gpiochip-nonexistent", 17, error), nullptr);
  EXPECT_TRUE(contains(error.c_str(), "/dev/gpiochip-nonexistent line 17")) << error.c_str();
  EXPECT_TRUE(contains(error.c_str(), "No such file or directory")) << error.c_str();
  EXPECT_EQ(hal::LinuxGpioOutput::open("/dev/gpiochip-nonexistent", 5, false, error), nullptr);
  EXPECT_TRUE(contains(error.c_str(), "/dev/gpiochip-nonexistent line 5")) << error.c_str();
}

TEST(HalGpio, RealChip) {
  const auto chips = devices("gpiochip");
  if (chips.empty()) GTEST_SKIP() << "no /dev/gpiochip* on this machine";
  // Which line is free is board specific: ELBOWCAL_TEST_GPIO_LINE=<chip>:<offset> selects one.
  const char* spec = std::getenv("ELBOWCAL_TEST_GPIO_LINE");
  if (spec == nullptr) GTEST_SKIP() << "set ELBOWCAL_TEST_GPIO_LINE=/dev/gpiochipN:offset to test a free line";
  const std::string s(spec);
  const auto colon = s.rfind(':');
  ASSERT_NE(colon, std::string::npos) << "ELBOWCAL_TEST_GPIO_LINE must be chip:offset";
  const std::string chip = s.substr(0, colon);
  const auto offset = static_cast<unsigned>(std::stoul(s.substr(colon + 1)));
  hal::ErrorText error;
  hal::GpioInputOptions options;
  options.edges = hal::EdgeKind::both;
  auto line = hal::LinuxGpioInput::open(chip.c_str(), offset, error, options);
  ASSERT_NE(line, nullptr) << error.c_str();
  EXPECT_GE(line->event_fd(), 0);
  hal::EdgeEvent event;
  const auto w = line->wait_edge(1'000'000, event);
  EXPECT_NE(w, hal::EdgeEventSource::Wait::error) << line->last_error();
}

namespace {

/// A line whose event fd is a pipe: writing one byte = one edge stamped with the given time.
class PipeLine final : public hal::EdgeEventSource {
 public:
  PipeLine() { EXPECT_EQ(::pipe(fds_), 0); }
  ~PipeLine() override {
    ::close(fds_[0]);
    ::close(fds_[1]);
  }
  void fire(int64_t t_ns) {
    t_ns_ = t_ns;
    const char byte = 1;
    EXPECT_EQ(::write(fds_[1], &byte, 1), 1);
  }
  Wait wait_edge(int64_t, hal::EdgeEvent& event) override {
    char byte = 0;
    if (::read(fds_[0], &byte, 1) != 1) return Wait::error;
    event = {t_ns_, true};
    return Wait::event;
  }
  bool level() override { return false; }
  int event_fd() const override { return fds_[0]; }
  const char* name() const override { return "pipe"; }
  const char* last_error() const override { return ""; }

 private:
  int fds_[2] = {-1, -1};
  int64_t t_ns_ = 0;
};

/// A simulated line with edges at fixed times on a clock.
class ScheduledLine final : public hal::EdgeEventSource {
 public:
  ScheduledLine(const hal::MonotonicClock& clock, std::vector<int64_t> times) : clock_(clock), times_(std::move(times)) {}
  Wait wait_edge(int64_t timeout_ns, hal::EdgeEvent& event) override {
    const int64_t deadline = clock_.now_ns() + timeout_ns;
    for (;;) {
      if (next_ < times_.size() && times_[next_] <= clock_.now_ns()) {
        event = {times_[next_++], true};
        return Wait::event;
      }
      if (clock_.now_ns() >= deadline) return Wait::timeout;
      clock_.sleep_until_ns(std::min(deadline, next_edge_ns()));
    }
  }
  bool level() override { return false; }
  int64_t next_edge_ns() const override {
    return next_ < times_.size() ? times_[next_] : std::numeric_limits<int64_t>::max();
  }
  const char* name() const override { return "scheduled"; }
  const char* last_error() const override { return ""; }

 private:
  const hal::MonotonicClock& clock_;
  std::vector<int64_t> times_;
  std::size_t next_ = 0;
};

}  // namespace

TEST(HalWaitAnyEdge, FileDescriptorLinesThroughPoll) {
  hal::SystemClock clock;
  PipeLine a, b;
  hal::EdgeEventSource* lines[] = {&a, &b};
  std::size_t which = 99;
  hal::EdgeEvent event;
  EXPECT_EQ(hal::wait_any_edge(lines, clock, 2'000'000, which, event), hal::EdgeEventSource::Wait::timeout);
  b.fire(12345);
  EXPECT_EQ(hal::wait_any_edge(lines, clock, 100'000'000, which, event), hal::EdgeEventSource::Wait::event);
  EXPECT_EQ(which, 1u);
  EXPECT_EQ(event.t_ns, 12345);
  a.fire(777);
  EXPECT_EQ(hal::wait_any_edge(lines, clock, 100'000'000, which, event), hal::EdgeEventSource::Wait::event);
  EXPECT_EQ(which, 0u);
  EXPECT_EQ(event.t_ns, 777);
}

TEST(HalWaitAnyEdge, SimulatedLinesInTimeOrder) {
  hal::ManualClock clock(0);
  ScheduledLine a(clock, {10, 30, 50});
  ScheduledLine b(clock, {20, 25, 60});
  hal::EdgeEventSource* lines[] = {&a, &b};
  std::vector<std::pair<std::size_t, int64_t>> got;
  std::size_t which = 0;
  hal::EdgeEvent event;
  while (hal::wait_any_edge(lines, clock, 1000, which, event) == hal::EdgeEventSource::Wait::event)
    got.emplace_back(which, event.t_ns);
  const std::vector<std::pair<std::size_t, int64_t>> expected = {{0, 10}, {1, 20}, {1, 25}, {0, 30}, {0, 50}, {1, 60}};
  EXPECT_EQ(got, expected);
  EXPECT_GE(clock.now_ns(), 60 + 1000);  // the final call timed out a full timeout after the last edge
}

TEST(HalWaitAnyEdge, RejectsTooManyOrNoLines) {
  hal::ManualClock clock(0);
  std::size_t which = 0;
  hal::EdgeEvent event;
  EXPECT_EQ(hal::wait_any_edge({}, clock, 10, which, event), hal::EdgeEventSource::Wait::error);
  ScheduledLine l(clock, {});
  std::vector<hal::EdgeEventSource*> many(hal::kMaxWaitLines + 1, &l);
  EXPECT_EQ(hal::wait_any_edge(many, clock, 10, which, event), hal::EdgeEventSource::Wait::error);
}
