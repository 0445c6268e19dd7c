// elbowd's configuration: a TOML file (toml++), every key validated. Unknown keys, wrong types and
// out-of-range values are errors that name the file, the line and the column. The layout and every
// key are documented in docs/firmware.md and in the default config firmware/deploy/elbowd.toml.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "elbowcal/tracker.hpp"

namespace elbowcal::firmware {

enum class BusType : uint8_t { i2c, spi };
enum class StdoutFormat : uint8_t { csv, json, none };

/// One IMU: an LSM6DSO and optionally a LIS3MDL next to it.
struct ImuConfig {
  uint8_t address = 0x6A;            ///< LSM6DSO I2C 7-bit address (0x6A or 0x6B, SA0); i2c only
  std::string spi_device;            ///< LSM6DSO spidev node, e.g. "/dev/spidev0.0"; spi only
  bool mag_enabled = false;          ///< a LIS3MDL is fitted and read with this IMU (9D)
  uint8_t mag_address = 0x1C;        ///< LIS3MDL I2C address (0x1C or 0x1E); i2c only
  std::string mag_spi_device;        ///< LIS3MDL spidev node; spi only
  unsigned int1_line = 17;           ///< GPIO line of the LSM6DSO's INT1 (data-ready) on gpio.chip
  std::string variant = "LSM6DSO";   ///< "LSM6DSO", "LSM6DSOX" or "LSM6DSO32" (all read WHO_AM_I 0x6C)
  /// Mount matrices (firmware/mount.hpp): v_board = M v_chip. imu_mount for the LSM6DSO's gyro and
  /// accelerometer, mag_mount for the LIS3MDL. Config: "x,y,z" style signed axes or 3 rows of 3.
  Mat3 imu_mount = Mat3::Identity();
  Mat3 mag_mount = Mat3::Identity();
};

struct Config {
  // [bus]
  BusType bus_type = BusType::i2c;   ///< "i2c" or "spi"
  std::string i2c_device = "/dev/i2c-1";  ///< i2c-dev node (Pi: I2C1 on GPIO2/3)
  uint32_t spi_speed_hz = 8'000'000; ///< SPI clock [Hz], 100 kHz..10 MHz
  // [imu.upper], [imu.fore]
  ImuConfig upper{0x6A, "/dev/spidev0.0", false, 0x1C, "", 17, "LSM6DSO", Mat3::Identity(), Mat3::Identity()};
  ImuConfig fore{0x6B, "/dev/spidev0.1", false, 0x1E, "", 27, "LSM6DSO", Mat3::Identity(), Mat3::Identity()};
  // [gpio]
  std::string gpio_chip = "gpiochip0";  ///< GPIO character device ("gpiochip0" or "/dev/gpiochip0")
  int button_line = 22;              ///< zero-pose button line; -1 = no button
  bool button_active_low = true;     ///< button wired to ground with a pull-up
  int64_t debounce_ms = 30;          ///< the button must be stable this long [ms], 1..500
  int led_line = 23;                 ///< status LED line; -1 = no LED
  bool led_active_low = false;       ///< LED wired from 3V3 to the line
  // [output]
  StdoutFormat stdout_format = StdoutFormat::csv;  ///< "csv", "json" or "none"
  bool full_precision = false;       ///< numbers in shortest round-trip form instead of fixed decimals
  bool udp_enabled = false;          ///< send each output row as a JSON datagram
  std::string udp_address = "127.0.0.1";  ///< IPv4 destination of the datagrams
  uint16_t udp_port = 9870;          ///< destination port
  bool raw_log_enabled = true;       ///< write the raw-data log (recording CSV)
  std::string raw_log_dir = "/var/lib/elbowd";  ///< directory for elbowd-<date>-<time>.csv
  int64_t raw_log_flush_ms = 500;    ///< flush (and fdatasync) at least this often [ms], 50..1000
  // [output] live web view (docs/live-view.md)
  bool http_enabled = false;         ///< output.http is set: serve the live view
  std::string http_address = "127.0.0.1";  ///< IPv4 address to listen on ("PORT" alone: loopback)
  uint16_t http_port = 0;            ///< TCP port
  int http_max_clients = 4;          ///< /events streams at once, 1..16; more get 503
  std::string http_token;            ///< POST /rezero needs it; "" = re-zero over HTTP disabled
  std::string http_web_dir;          ///< the page's files; "" = next to elbowd (../share/elbowcal/web)
  // [tracker]
  ArmSide side = ArmSide::right;     ///< "right" or "left": pronation sign
  /// "auto" (default), "6d" or "9d": where R(1<-2)'s heading comes from (docs/heading.md). "6d"
  /// ignores the magnetometers (use it where the field at the zero pose may be disturbed); "9d"
  /// needs mag_enabled on both IMUs.
  HeadingMode heading = HeadingMode::automatic;
  // [pairing]
  int64_t pairing_delay_ms = 15;     ///< resample this far behind the tick [ms], 10..100
  // [realtime]
  bool realtime_enabled = true;      ///< try SCHED_FIFO + mlockall for the tick and acquisition threads
  int realtime_priority = 50;        ///< SCHED_FIFO priority of the tick thread (acquisition: +1), 1..98
  int cpu = -1;                      ///< pin the real-time threads to this CPU; -1 = no pinning
};

/// One validation error with its position (line/column 0 when not tied to a place in the file).
struct ConfigError {
  std::string file;
  uint32_t line = 0;
  uint32_t column = 0;
  std::string message;
  std::string to_string() const;  ///< "file:line:column: message"
};

struct ConfigResult {
  Config config;
  std::vector<ConfigError> errors;  ///< empty: config is valid
  bool ok() const { return errors.empty(); }
};

/// Parses and validates TOML text; `file` only names it in errors. Keys absent from the text keep
/// their defaults.
ConfigResult parse_config(const std::string& text, const std::string& file);
/// Reads and validates a file (a missing or unreadable file is an error).
ConfigResult load_config(const std::string& path);

const char* to_string(BusType t);
const char* to_string(StdoutFormat f);

}  // namespace elbowcal::firmware
