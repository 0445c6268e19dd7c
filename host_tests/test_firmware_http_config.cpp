// The live view's configuration: output.http's "PORT" / "ADDR:PORT", the client limit, the re-zero
// token and the page directory; the shipped config leaves it off; bad values name their line.
#include <gtest/gtest.h>

#include <string>

#include "elbowcal/firmware/config.hpp"
#include "elbowcal/firmware/http_server.hpp"

namespace {

using elbowcal::firmware::check_http_token;
using elbowcal::firmware::ConfigResult;
using elbowcal::firmware::load_config;
using elbowcal::firmware::parse_config;
using elbowcal::firmware::parse_http_address;

const std::string kDefaultConfig = std::string(ELBOWCAL_SOURCE_DIR) + "/firmware/deploy/elbowd.toml";

TEST(FirmwareHttpConfig, ShippedConfigLeavesTheLiveViewOff) {
  const ConfigResult r = load_config(kDefaultConfig);
  ASSERT_TRUE(r.ok());
  EXPECT_FALSE(r.config.http_enabled);
  EXPECT_TRUE(r.config.http_token.empty());
  EXPECT_EQ(r.config.http_max_clients, elbowcal::firmware::Config{}.http_max_clients);
}

TEST(FirmwareHttpConfig, APortAloneMeansLoopback) {
  const ConfigResult r = parse_config("[output]\nhttp = \"8080\"\n", "t.toml");
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(r.config.http_enabled);
  EXPECT_EQ(r.config.http_address, "127.0.0.1");
  EXPECT_EQ(r.config.http_port, 8080);
}

TEST(FirmwareHttpConfig, TheConfigMayNameAnyAddress) {
  const ConfigResult r = parse_config(
      "[output]\nhttp = \"0.0.0.0:8081\"\nhttp_max_clients = 2\nhttp_token = \"abcdefghijkl-012\"\n"
      "http_web_dir = \"/srv/web\"\n",
      "t.toml");
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r.config.http_address, "0.0.0.0");
  EXPECT_EQ(r.config.http_port, 8081);
  EXPECT_EQ(r.config.http_max_clients, 2);
  EXPECT_EQ(r.config.http_token, "abcdefghijkl-012");
  EXPECT_EQ(r.config.http_web_dir, "/srv/web");
}

TEST(FirmwareHttpConfig, BadValuesNameTheirLine) {
  const struct {
    const char* text;
    const char* expect;
  } cases[] = {
      {"[output]\nhttp = \"localhost:80\"\n", "t.toml:2:8: 'output.http' = \"localhost:80\": \"localhost\" is not an IPv4"},
      {"[output]\nhttp = \"127.0.0.1:0\"\n", "the port must be in [1, 65535]"},
      {"[output]\nhttp = \"127.0.0.1:http\"\n", "needs PORT or ADDR:PORT"},
      {"[output]\nhttp = 8080\n", "must be a string"},
      {"[output]\nhttp_max_clients = 17\n", "out of range [1, 16]"},
      {"[output]\nhttp_token = \"short\"\n", "t.toml:2:14: 'output.http_token' = \"short\": must be 12 to 128"},
      {"[output]\nhttp_token = \"has spaces in it\"\n", "may hold only"},
      {"[output]\nhttp_web_dir = \"web\"\n", "must be an absolute directory path"},
  };
  for (const auto& c : cases) {
    const ConfigResult r = parse_config(c.text, "t.toml");
    ASSERT_FALSE(r.ok()) << c.text;
    EXPECT_NE(r.errors[0].to_string().find(c.expect), std::string::npos) << r.errors[0].to_string();
  }
}

TEST(FirmwareHttpConfig, AddressParsing) {
  std::string address;
  uint16_t port = 0;
  bool loopback = false;
  EXPECT_EQ(parse_http_address("127.1.2.3:9", address, port, loopback), "");
  EXPECT_TRUE(loopback);
  EXPECT_EQ(address, "127.1.2.3");
  EXPECT_EQ(port, 9);
  EXPECT_EQ(parse_http_address("192.168.1.5:8080", address, port, loopback), "");
  EXPECT_FALSE(loopback);
  EXPECT_NE(parse_http_address("", address, port, loopback), "");
  EXPECT_NE(parse_http_address(":", address, port, loopback), "");
  EXPECT_NE(parse_http_address("1.2.3.4:65536", address, port, loopback), "");
  EXPECT_NE(parse_http_address("[::1]:80", address, port, loopback), "");
  EXPECT_EQ(check_http_token("abcdefghijkl"), "");
  EXPECT_NE(check_http_token(std::string(129, 'a')), "");
  EXPECT_NE(check_http_token("abcdefghijk\""), "");
}

}  // namespace
