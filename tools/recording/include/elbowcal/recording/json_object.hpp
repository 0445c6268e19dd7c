// JsonObject: builds one JSON object as text, for elbow-replay's --summary-json: numbers in the
// shortest round-trip form (append_shortest), null when absent or non-finite, strings escaped.
#pragma once

#include <cstdint>
#include <cstdio>
#include <string>

#include "elbowcal/recording/output_csv.hpp"
#include "elbowcal/types.hpp"

namespace elbowcal::recording {

struct JsonObject {
  std::string text = "{";
  bool first = true;
  void key(const char* k) {
    if (!first) text += ',';
    first = false;
    text += '"';
    text += k;
    text += "\":";
  }
  void number(const char* k, double v) {
    key(k);
    if (!append_shortest(text, v)) text += "null";
  }
  void number_or_null(const char* k, bool valid, double v) {
    key(k);
    if (!valid || !append_shortest(text, v)) text += "null";
  }
  void integer(const char* k, uint64_t v) {
    key(k);
    text += std::to_string(v);
  }
  void boolean(const char* k, bool v) {
    key(k);
    text += v ? "true" : "false";
  }
  void string(const char* k, const std::string& v) {
    key(k);
    text += '"';
    for (const char c : v) {
      const auto u = static_cast<unsigned char>(c);
      if (c == '"' || c == '\\') {
        text += '\\';
        text += c;
      } else if (u < 0x20) {
        char buf[8];
        std::snprintf(buf, sizeof buf, "\\u%04x", u);
        text += buf;
      } else {
        text += c;
      }
    }
    text += '"';
  }
  void vec(const char* k, bool valid, const Vec3& v) {
    key(k);
    if (!valid || !v.allFinite()) {
      text += "null";
      return;
    }
    text += '[';
    for (int i = 0; i < 3; ++i) {
      if (i) text += ',';
      append_shortest(text, v[i]);
    }
    text += ']';
  }
  void raw(const char* k, const std::string& json) {
    key(k);
    text += json;
  }
  std::string done() { return text + "}"; }
};

}  // namespace elbowcal::recording
