#include "elbowcal/firmware/config.hpp"
#include "elbowcal/firmware/http_server.hpp"

#include <arpa/inet.h>

#include <filesystem>
#include <cstdio>
#include <fstream>
#include <functional>
#include <initializer_list>
#include <sstream>
#include <string_view>

#include <toml++/toml.h>

#include "elbowcal/drivers/lsm6dso.hpp"
#include "elbowcal/firmware/mount.hpp"

// GCC 12 at -O3 reports a false -Wrestrict inside std::string's operator+(const char*, string&&)
// (GCC bug 105651); this file only builds error messages that way, off the tick path.
#if defined(__GNUC__) && !defined(__clang__) && __GNUC__ == 12
#pragma GCC diagnostic ignored "-Wrestrict"
#endif

namespace elbowcal::firmware {

const char* to_string(BusType t) { return t == BusType::i2c ? "i2c" : "spi"; }
const char* to_string(StdoutFormat f) {
  switch (f) {
    case StdoutFormat::csv: return "csv";
    case StdoutFormat::json: return "json";
    case StdoutFormat::none: return "none";
  }
  return "?";
}

std::string ConfigError::to_string() const {
  std::ostringstream s;
  s << file;
  if (line > 0) s << ':' << line << ':' << column;
  s << ": " << message;
  return s.str();
}

namespace {

const char* type_name(const toml::node& n) {
  switch (n.type()) {
    case toml::node_type::table: return "a table";
    case toml::node_type::array: return "an array";
    case toml::node_type::string: return "a string";
    case toml::node_type::integer: return "an integer";
    case toml::node_type::floating_point: return "a float";
    case toml::node_type::boolean: return "a boolean";
    case toml::node_type::date: return "a date";
    case toml::node_type::time: return "a time";
    case toml::node_type::date_time: return "a date-time";
    default: return "nothing";
  }
}

// Walks the document section by section. Every key a section may hold is declared through one of
// the get_* calls before finish_section(), which reports whatever else the section contains.
class Validator {
 public:
  Validator(const std::string& file, ConfigResult& result) : file_(file), result_(result) {}

  void error_at(const toml::source_region& where, const std::string& message) {
    result_.errors.push_back({file_, where.begin.line, where.begin.column, message});
  }

  /// The sub-table `name` of parent (nullptr if absent or not a table; the latter is an error).
  const toml::table* table(const toml::table& parent, std::string_view name, const std::string& path) {
    declare(path, std::string(name));
    const toml::node* n = parent.get(name);
    if (n == nullptr) return nullptr;
    if (!n->is_table()) {
      error_at(n->source(), "'" + path_join(path, name) + "' must be a table ([" + path_join(path, name) +
                                "]), not " + type_name(*n));
      return nullptr;
    }
    return n->as_table();
  }

  void get_bool(const toml::table* t, const std::string& path, std::string_view key, bool& out) {
    declare(path, std::string(key));
    const toml::node* n = find(t, key);
    if (n == nullptr) return;
    if (auto v = n->value_exact<bool>()) {
      out = *v;
    } else {
      error_at(n->source(), "'" + path_join(path, key) + "' must be a boolean (true/false), not " + type_name(*n));
    }
  }

  bool get_int(const toml::table* t, const std::string& path, std::string_view key, int64_t lo, int64_t hi,
               int64_t& out) {
    declare(path, std::string(key));
    const toml::node* n = find(t, key);
    if (n == nullptr) return false;
    auto v = n->value_exact<int64_t>();
    if (!v) {
      error_at(n->source(), "'" + path_join(path, key) + "' must be an integer, not " + type_name(*n));
      return false;
    }
    if (*v < lo || *v > hi) {
      error_at(n->source(), "'" + path_join(path, key) + "' = " + std::to_string(*v) + " is out of range [" +
                                std::to_string(lo) + ", " + std::to_string(hi) + "]");
      return false;
    }
    out = *v;
    return true;
  }

  template <typename T>
  void get_int_as(const toml::table* t, const std::string& path, std::string_view key, int64_t lo, int64_t hi,
                  T& out) {
    int64_t v = 0;
    if (get_int(t, path, key, lo, hi, v)) out = static_cast<T>(v);
  }

  /// A string; `check` returns an empty string when the value is acceptable, else the reason.
  void get_string(const toml::table* t, const std::string& path, std::string_view key, std::string& out,
                  const std::function<std::string(const std::string&)>& check = {}) {
    declare(path, std::string(key));
    const toml::node* n = find(t, key);
    if (n == nullptr) return;
    auto v = n->value_exact<std::string>();
    if (!v) {
      error_at(n->source(), "'" + path_join(path, key) + "' must be a string, not " + type_name(*n));
      return;
    }
    // A NUL would cut a path short where the OS reads it, other control characters are never meant.
    for (std::size_t i = 0; i < v->size(); ++i) {
      const unsigned char c = static_cast<unsigned char>((*v)[i]);
      if (c >= 0x20 && c != 0x7F) continue;
      char code[16];
      std::snprintf(code, sizeof code, "U+%04X", static_cast<unsigned>(c));
      std::string why("'");
      why += path_join(path, key);
      why += "' contains the control character ";
      why += code;
      why += " at character ";
      why += std::to_string(i + 1);
      why += " of the string; paths and names cannot hold control characters";
      error_at(n->source(), why);
      return;
    }
    if (check) {
      const std::string why = check(*v);
      if (!why.empty()) {
        error_at(n->source(), "'" + path_join(path, key) + "' = \"" + *v + "\": " + why);
        return;
      }
    }
    out = *v;
  }

  /// One of a fixed set of words.
  template <typename E>
  void get_enum(const toml::table* t, const std::string& path, std::string_view key,
                std::initializer_list<std::pair<const char*, E>> choices, E& out) {
    std::string word;
    bool found = false;
    std::string list;
    for (const auto& c : choices) list += std::string(list.empty() ? "" : ", ") + "\"" + c.first + "\"";
    get_string(t, path, key, word, [&](const std::string& v) -> std::string {
      for (const auto& c : choices) {
        if (v == c.first) {
          out = c.second;
          found = true;
          return "";
        }
      }
      return "must be one of " + list;
    });
    (void)found;
  }

  /// A mount matrix: "x,-y,z" signed axes or [[a,b,c],[d,e,f],[g,h,i]]; it must be a rotation.
  void get_mount(const toml::table* t, const std::string& path, std::string_view key, Mat3& out) {
    declare(path, std::string(key));
    const toml::node* n = find(t, key);
    if (n == nullptr) return;
    const std::string name = path_join(path, key);
    Mat3 m = Mat3::Zero();
    if (auto text = n->value_exact<std::string>()) {
      const std::string why = parse_axes(*text, m);
      if (!why.empty()) {
        error_at(n->source(), "'" + name + "' = \"" + *text + "\" " + why);
        return;
      }
    } else if (const toml::array* rows = n->as_array(); rows != nullptr && rows->size() == 3) {
      for (std::size_t r = 0; r < 3; ++r) {
        const toml::array* row = (*rows)[r].as_array();
        if (row == nullptr || row->size() != 3) {
          error_at(n->source(), "'" + name + "' row " + std::to_string(r + 1) + " must be an array of 3 numbers");
          return;
        }
        for (std::size_t c = 0; c < 3; ++c) {
          const toml::node& v = (*row)[c];
          if (auto d = v.value<double>(); d && (v.is_integer() || v.is_floating_point())) {
            m(static_cast<int>(r), static_cast<int>(c)) = *d;
          } else {
            error_at(v.source(), "'" + name + "' row " + std::to_string(r + 1) + " must hold numbers, not " +
                                     type_name(v));
            return;
          }
        }
      }
    } else {
      error_at(n->source(), "'" + name + "' must be signed axes such as \"y,-x,z\" or 3 rows of 3 numbers, not " +
                                type_name(*n));
      return;
    }
    const std::string why = check_mount(m);
    if (!why.empty()) {
      error_at(n->source(), "'" + name + "' " + why);
      return;
    }
    out = m;
  }

  /// Reports every key of t not declared under path.
  void finish_section(const toml::table* t, const std::string& path) {
    if (t == nullptr) return;
    for (auto&& [k, v] : *t) {
      const std::string key(k.str());
      bool known = false;
      for (const auto& d : declared_) {
        if (d.first == path && d.second == key) known = true;
      }
      if (!known) {
        std::string allowed;
        for (const auto& d : declared_) {
          if (d.first == path) allowed += std::string(allowed.empty() ? "" : ", ") + d.second;
        }
        const std::string where = path.empty() ? "at the top level" : "in [" + path + "]";
        error_at(k.source(), "unknown key '" + key + "' " + where + " (known: " + allowed + ")");
      }
      (void)v;
    }
  }

 private:
  static std::string path_join(const std::string& path, std::string_view key) {
    return path.empty() ? std::string(key) : path + "." + std::string(key);
  }
  static const toml::node* find(const toml::table* t, std::string_view key) {
    return t == nullptr ? nullptr : t->get(key);
  }
  void declare(const std::string& path, const std::string& key) { declared_.emplace_back(path, key); }

  const std::string& file_;
  ConfigResult& result_;
  std::vector<std::pair<std::string, std::string>> declared_;
};

std::string check_device_path(const std::string& v, const char* prefix) {
  if (v.rfind(prefix, 0) != 0) return std::string("must start with ") + prefix;
  if (v.size() >= 64) return "is too long (at most 63 characters)";
  return "";
}

void read_imu(Validator& val, const toml::table* imu, const std::string& path, ImuConfig& out) {
  const toml::table* t = imu == nullptr ? nullptr : val.table(*imu, path.substr(4), "imu");
  val.get_int_as(t, path, "address", 0x6A, 0x6B, out.address);
  val.get_string(t, path, "spi_device", out.spi_device,
                 [](const std::string& v) { return check_device_path(v, "/dev/spidev"); });
  val.get_bool(t, path, "mag_enabled", out.mag_enabled);
  int64_t mag = out.mag_address;
  if (val.get_int(t, path, "mag_address", 0x1C, 0x1E, mag)) {
    if (mag != 0x1C && mag != 0x1E) {
      const toml::node* n = t->get("mag_address");
      val.error_at(n->source(), "'" + path + ".mag_address' must be 0x1C or 0x1E (LIS3MDL SA1 low/high), not " +
                                    std::to_string(mag));
    } else {
      out.mag_address = static_cast<uint8_t>(mag);
    }
  }
  val.get_string(t, path, "mag_spi_device", out.mag_spi_device,
                 [](const std::string& v) { return check_device_path(v, "/dev/spidev"); });
  val.get_int_as(t, path, "int1_line", 0, 511, out.int1_line);
  val.get_string(t, path, "variant", out.variant, [](const std::string& v) -> std::string {
    return drivers::find_lsm6dso_variant(v) != nullptr ? "" : "must be \"LSM6DSO\", \"LSM6DSOX\" or \"LSM6DSO32\"";
  });
  val.get_mount(t, path, "imu_mount", out.imu_mount);
  val.get_mount(t, path, "mag_mount", out.mag_mount);
  val.finish_section(t, path);
}

}  // namespace

ConfigResult parse_config(const std::string& text, const std::string& file) {
  ConfigResult result;
  toml::table doc;
  try {
    doc = toml::parse(text, file);
  } catch (const toml::parse_error& e) {
    result.errors.push_back({file, e.source().begin.line, e.source().begin.column,
                             "TOML syntax error: " + std::string(e.description())});
    return result;
  }
  Config& c = result.config;
  Validator val(file, result);

  const toml::table* bus = val.table(doc, "bus", "");
  val.get_enum<BusType>(bus, "bus", "type", {{"i2c", BusType::i2c}, {"spi", BusType::spi}}, c.bus_type);
  val.get_string(bus, "bus", "i2c_device", c.i2c_device,
                 [](const std::string& v) { return check_device_path(v, "/dev/i2c-"); });
  val.get_int_as(bus, "bus", "spi_speed_hz", 100'000, 10'000'000, c.spi_speed_hz);
  val.finish_section(bus, "bus");

  const toml::table* imu = val.table(doc, "imu", "");
  read_imu(val, imu, "imu.upper", c.upper);
  read_imu(val, imu, "imu.fore", c.fore);
  val.finish_section(imu, "imu");

  const toml::table* gpio = val.table(doc, "gpio", "");
  val.get_string(gpio, "gpio", "chip", c.gpio_chip, [](const std::string& v) -> std::string {
    if (v.rfind("gpiochip", 0) != 0 && v.rfind("/dev/gpiochip", 0) != 0)
      return "must be \"gpiochipN\" or \"/dev/gpiochipN\"";
    return v.size() < 64 ? "" : "is too long";
  });
  val.get_int_as(gpio, "gpio", "button_line", -1, 511, c.button_line);
  val.get_bool(gpio, "gpio", "button_active_low", c.button_active_low);
  val.get_int(gpio, "gpio", "debounce_ms", 1, 500, c.debounce_ms);
  val.get_int_as(gpio, "gpio", "led_line", -1, 511, c.led_line);
  val.get_bool(gpio, "gpio", "led_active_low", c.led_active_low);
  val.finish_section(gpio, "gpio");

  const toml::table* out = val.table(doc, "output", "");
  val.get_enum<StdoutFormat>(out, "output", "stdout",
                             {{"csv", StdoutFormat::csv}, {"json", StdoutFormat::json}, {"none", StdoutFormat::none}},
                             c.stdout_format);
  val.get_bool(out, "output", "full_precision", c.full_precision);
  val.get_bool(out, "output", "udp", c.udp_enabled);
  val.get_string(out, "output", "udp_address", c.udp_address, [](const std::string& v) -> std::string {
    in_addr addr{};
    return inet_pton(AF_INET, v.c_str(), &addr) == 1 ? "" : "is not an IPv4 address (e.g. \"127.0.0.1\")";
  });
  val.get_int_as(out, "output", "udp_port", 1, 65535, c.udp_port);
  val.get_bool(out, "output", "raw_log", c.raw_log_enabled);
  val.get_string(out, "output", "raw_log_dir", c.raw_log_dir, [](const std::string& v) -> std::string {
    if (v.empty() || v[0] != '/') return "must be an absolute directory path";
    return v.size() < 200 ? "" : "is too long (at most 199 characters)";
  });
  val.get_int(out, "output", "raw_log_flush_ms", 50, 1000, c.raw_log_flush_ms);
  std::string http;
  val.get_string(out, "output", "http", http, [&c](const std::string& v) -> std::string {
    if (v.empty()) return "";  // "" = off, as when absent
    bool loopback = false;
    return parse_http_address(v, c.http_address, c.http_port, loopback);
  });
  c.http_enabled = !http.empty();
  val.get_int_as(out, "output", "http_max_clients", 1, HttpServer::kMaxClientsLimit, c.http_max_clients);
  val.get_string(out, "output", "http_token", c.http_token, [](const std::string& v) {
    return v.empty() ? std::string() : check_http_token(v);  // "" = re-zero over HTTP disabled
  });
  val.get_string(out, "output", "http_web_dir", c.http_web_dir, [](const std::string& v) -> std::string {
    return v.empty() || v[0] == '/' ? "" : "must be an absolute directory path";
  });
  val.finish_section(out, "output");

  const toml::table* tracker = val.table(doc, "tracker", "");
  val.get_enum<ArmSide>(tracker, "tracker", "side", {{"right", ArmSide::right}, {"left", ArmSide::left}}, c.side);
  val.get_enum<HeadingMode>(tracker, "tracker", "heading",
                            {{"auto", HeadingMode::automatic}, {"6d", HeadingMode::imu_6d}, {"9d", HeadingMode::mag_9d}},
                            c.heading);
  val.finish_section(tracker, "tracker");

  const toml::table* pairing = val.table(doc, "pairing", "");
  val.get_int(pairing, "pairing", "delay_ms", 10, 100, c.pairing_delay_ms);
  val.finish_section(pairing, "pairing");

  const toml::table* rt = val.table(doc, "realtime", "");
  val.get_bool(rt, "realtime", "enabled", c.realtime_enabled);
  val.get_int_as(rt, "realtime", "priority", 1, 98, c.realtime_priority);
  val.get_int_as(rt, "realtime", "cpu", -1, 1023, c.cpu);
  val.finish_section(rt, "realtime");

  val.finish_section(&doc, "");

  // Cross-key checks, reported at the top of the file's section when it exists.
  auto where = [&](const toml::table* t) { return t ? t->source() : toml::source_region{}; };
  if (c.upper.int1_line == c.fore.int1_line) {
    val.error_at(where(imu), "imu.upper.int1_line and imu.fore.int1_line are the same line (" +
                                 std::to_string(c.upper.int1_line) + ")");
  }
  const int lines[] = {static_cast<int>(c.upper.int1_line), static_cast<int>(c.fore.int1_line)};
  for (int l : lines) {
    if (l == c.button_line) val.error_at(where(gpio), "gpio.button_line " + std::to_string(l) + " is also an INT1 line");
    if (l == c.led_line) val.error_at(where(gpio), "gpio.led_line " + std::to_string(l) + " is also an INT1 line");
  }
  if (c.button_line >= 0 && c.button_line == c.led_line) {
    val.error_at(where(gpio), "gpio.button_line and gpio.led_line are the same line");
  }
  if (c.bus_type == BusType::i2c && c.upper.address == c.fore.address) {
    val.error_at(where(imu), "imu.upper.address and imu.fore.address are both " + std::to_string(c.upper.address) +
                                 ": two LSM6DSO on one I2C bus need SA0 low (0x6A) and high (0x6B)");
  }
  if (c.bus_type == BusType::i2c && c.upper.mag_enabled && c.fore.mag_enabled &&
      c.upper.mag_address == c.fore.mag_address) {
    val.error_at(where(imu), "imu.upper.mag_address and imu.fore.mag_address are the same");
  }
  if (c.heading == HeadingMode::mag_9d && !(c.upper.mag_enabled && c.fore.mag_enabled)) {
    const toml::node* key = tracker ? tracker->get("heading") : nullptr;
    val.error_at(key ? key->source() : where(tracker),
                 "tracker.heading = \"9d\" needs mag_enabled = true on imu.upper and imu.fore");
  }
  if (c.bus_type == BusType::spi) {
    if (c.upper.spi_device == c.fore.spi_device)
      val.error_at(where(imu), "imu.upper.spi_device and imu.fore.spi_device are the same chip select");
    for (const ImuConfig* i : {&c.upper, &c.fore}) {
      if (i->mag_enabled && i->mag_spi_device.empty())
        val.error_at(where(imu), "bus.type = \"spi\" with mag_enabled needs mag_spi_device for each IMU");
    }
  }
  return result;
}

ConfigResult load_config(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) {
    ConfigResult r;
    r.errors.push_back({path, 0, 0, "is a directory, not a config file (give the path of a .toml file)"});
    return r;
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    ConfigResult r;
    r.errors.push_back({path, 0, 0, "cannot open the config file"});
    return r;
  }
  std::ostringstream text;
  text << in.rdbuf();
  return parse_config(text.str(), path);
}

}  // namespace elbowcal::firmware
