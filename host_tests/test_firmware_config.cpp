// elbowd's TOML config: the shipped default parses clean and equals the built-in defaults; every
// kind of bad key is reported with its line and column.
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>

#include "elbowcal/firmware/config.hpp"

namespace {

using elbowcal::firmware::BusType;
using elbowcal::firmware::Config;
using elbowcal::firmware::ConfigResult;
using elbowcal::firmware::load_config;
using elbowcal::firmware::parse_config;
using elbowcal::firmware::StdoutFormat;

const std::string kDefaultConfig = std::string(ELBOWCAL_SOURCE_DIR) + "/firmware/deploy/elbowd.toml";

std::string all_errors(const ConfigResult& r) {
  std::string s;
  for (const auto& e : r.errors) s += e.to_string() + "\n";
  return s;
}

TEST(FirmwareConfig, ShippedDefaultIsValidAndMatchesBuiltInDefaults) {
  const ConfigResult r = load_config(kDefaultConfig);
  ASSERT_TRUE(r.ok()) << all_errors(r);
  const Config d;
  const Config& c = r.config;
  EXPECT_EQ(c.bus_type, d.bus_type);
  EXPECT_EQ(c.i2c_device, d.i2c_device);
  EXPECT_EQ(c.spi_speed_hz, d.spi_speed_hz);
  EXPECT_EQ(c.upper.address, d.upper.address);
  EXPECT_EQ(c.fore.address, d.fore.address);
  EXPECT_EQ(c.upper.spi_device, d.upper.spi_device);
  EXPECT_EQ(c.fore.spi_device, d.fore.spi_device);
  EXPECT_EQ(c.upper.mag_address, d.upper.mag_address);
  EXPECT_EQ(c.fore.mag_address, d.fore.mag_address);
  EXPECT_EQ(c.upper.mag_enabled, d.upper.mag_enabled);
  EXPECT_EQ(c.upper.int1_line, d.upper.int1_line);
  EXPECT_EQ(c.fore.int1_line, d.fore.int1_line);
  EXPECT_EQ(c.gpio_chip, d.gpio_chip);
  EXPECT_EQ(c.button_line, d.button_line);
  EXPECT_EQ(c.led_line, d.led_line);
  EXPECT_EQ(c.debounce_ms, d.debounce_ms);
  EXPECT_EQ(c.stdout_format, d.stdout_format);
  EXPECT_EQ(c.udp_enabled, d.udp_enabled);
  EXPECT_EQ(c.udp_address, d.udp_address);
  EXPECT_EQ(c.udp_port, d.udp_port);
  EXPECT_EQ(c.raw_log_dir, d.raw_log_dir);
  EXPECT_EQ(c.raw_log_flush_ms, d.raw_log_flush_ms);
  EXPECT_EQ(c.side, d.side);
  EXPECT_EQ(c.heading, d.heading);
  EXPECT_EQ(c.pairing_delay_ms, d.pairing_delay_ms);
  EXPECT_EQ(c.realtime_priority, d.realtime_priority);
}

TEST(FirmwareConfig, EmptyFileGivesDefaults) {
  const ConfigResult r = parse_config("", "empty.toml");
  EXPECT_TRUE(r.ok());
  EXPECT_EQ(r.config.upper.address, 0x6A);
}

TEST(FirmwareConfig, ValuesAreRead) {
  const ConfigResult r = parse_config(R"(
[bus]
type = "spi"
[imu.upper]
spi_device = "/dev/spidev1.0"
mag_enabled = true
mag_spi_device = "/dev/spidev1.2"
int1_line = 5
[imu.fore]
spi_device = "/dev/spidev1.1"
int1_line = 6
[output]
stdout = "json"
udp = true
udp_address = "192.168.1.20"
udp_port = 5000
[tracker]
side = "left"
heading = "6d"
)",
                                      "x.toml");
  ASSERT_TRUE(r.ok()) << all_errors(r);
  EXPECT_EQ(r.config.bus_type, BusType::spi);
  EXPECT_EQ(r.config.upper.spi_device, "/dev/spidev1.0");
  EXPECT_TRUE(r.config.upper.mag_enabled);
  EXPECT_EQ(r.config.upper.int1_line, 5u);
  EXPECT_EQ(r.config.stdout_format, StdoutFormat::json);
  EXPECT_TRUE(r.config.udp_enabled);
  EXPECT_EQ(r.config.udp_address, "192.168.1.20");
  EXPECT_EQ(r.config.udp_port, 5000);
  EXPECT_EQ(r.config.side, elbowcal::ArmSide::left);
  EXPECT_EQ(r.config.heading, elbowcal::HeadingMode::imu_6d);
}

TEST(FirmwareConfig, NineDimensionalHeadingWithBothMagnetometersIsAccepted) {
  const ConfigResult r = parse_config(
      "[imu.upper]\nmag_enabled = true\n[imu.fore]\nmag_enabled = true\n"
      "[tracker]\nheading = \"9d\"\n",
      "x.toml");
  ASSERT_TRUE(r.ok()) << all_errors(r);
  EXPECT_EQ(r.config.heading, elbowcal::HeadingMode::mag_9d);
}

struct BadCase {
  const char* text;
  uint32_t line;
  const char* needle;  // must appear in the message
};

TEST(FirmwareConfig, EveryBadKeyNamesItsLine) {
  const BadCase cases[] = {
      {"[bus]\ntype = \"i2c\"\nspeed = 3\n", 3, "unknown key 'speed' in [bus]"},
      {"\n\n[bogus]\nx = 1\n", 3, "unknown key 'bogus' at the top level"},
      {"[bus]\ntype = \"can\"\n", 2, "must be one of \"i2c\", \"spi\""},
      {"[bus]\ni2c_device = \"/tmp/i2c\"\n", 2, "must start with /dev/i2c-"},
      {"[imu.upper]\naddress = 0x68\n", 2, "out of range"},
      {"[imu.fore]\nmag_address = 0x1D\n", 2, "must be 0x1C or 0x1E"},
      {"[imu.fore]\nint1_line = \"17\"\n", 2, "must be an integer, not a string"},
      {"[imu.left]\nint1_line = 3\n", 1, "unknown key 'left' in [imu]"},
      {"[gpio]\nbutton_line = 17\n", 1, "also an INT1 line"},
      {"[gpio]\n\ndebounce_ms = 0\n", 3, "out of range [1, 500]"},
      {"[output]\nudp_address = \"localhost\"\n", 2, "not an IPv4 address"},
      {"[output]\nudp = 1\n", 2, "must be a boolean"},
      {"[output]\nstdout = \"xml\"\n", 2, "must be one of"},
      {"[output]\nraw_log_dir = \"logs\"\n", 2, "absolute"},
      {"[tracker]\nside = \"middle\"\n", 2, "\"right\", \"left\""},
      {"[tracker]\nheading = \"7d\"\n", 2, "\"auto\", \"6d\", \"9d\""},
      {"[imu.upper]\nmag_enabled = true\n[tracker]\n\nheading = \"9d\"\n", 5, "needs mag_enabled = true on imu.upper and imu.fore"},
      {"[realtime]\npriority = 99\n", 2, "out of range"},
      {"[pairing]\ndelay_ms = 5\n", 2, "out of range"},
      {"bus = 3\n", 1, "must be a table"},
      {"[bus]\ntype = \"i2c\n", 2, "TOML syntax error"},
      {"[imu.upper]\naddress = 0x6B\n", 1, "both"},
  };
  for (const auto& c : cases) {
    const ConfigResult r = parse_config(c.text, "bad.toml");
    ASSERT_FALSE(r.ok()) << c.text;
    ASSERT_EQ(r.errors.size(), 1u) << all_errors(r);
    EXPECT_EQ(r.errors[0].line, c.line) << all_errors(r);
    EXPECT_NE(r.errors[0].message.find(c.needle), std::string::npos) << all_errors(r) << " wanted: " << c.needle;
    EXPECT_EQ(r.errors[0].to_string().rfind("bad.toml:" + std::to_string(c.line) + ":", 0), 0u)
        << r.errors[0].to_string();
  }
}

TEST(FirmwareConfig, SeveralErrorsAllReported) {
  const ConfigResult r = parse_config("[bus]\nfoo = 1\nbar = 2\n[output]\nudp_port = 0\n", "m.toml");
  ASSERT_EQ(r.errors.size(), 3u) << all_errors(r);
}

TEST(FirmwareConfig, AControlCharacterInAStringIsAnErrorAtItsKey) {
  // TOML allows \u0000 and other escapes; a NUL would cut the path short where the OS reads it.
  const char* cases[] = {"[output]\nraw_log_dir = \"/var/log/a\\u0000b\"\n",
                         "[output]\nraw_log_dir = \"/var/log/a\\tb\"\n",
                         "[bus]\ni2c_device = \"/dev/i2c-1\\u001b\"\n"};
  for (const char* text : cases) {
    const ConfigResult r = parse_config(text, "ctl.toml");
    ASSERT_EQ(r.errors.size(), 1u) << text << all_errors(r);
    EXPECT_EQ(r.errors[0].line, 2u) << all_errors(r);
    EXPECT_NE(r.errors[0].message.find("contains the control character U+00"), std::string::npos) << all_errors(r);
  }
  EXPECT_TRUE(parse_config("[output]\nraw_log_dir = \"/var/log/élbow\"\n", "ok.toml").ok());
}

TEST(FirmwareConfig, ADirectoryIsNotAConfig) {
  const ConfigResult r = load_config("/tmp");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.errors[0].to_string().find("/tmp: is a directory, not a config file"), std::string::npos)
      << r.errors[0].to_string();
}

TEST(FirmwareConfig, MissingFileIsAnError) {
  const ConfigResult r = load_config("/nonexistent/elbowd.toml");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.errors[0].to_string().find("/nonexistent/elbowd.toml"), std::string::npos);
}

}  // namespace
