// A fixed-size error text (no heap): what failed, on which device, with the errno text.
#pragma once

#include <cstdarg>
#include <cstddef>
#include <cstdio>

namespace elbowcal::hal {

struct ErrorText {
  static constexpr std::size_t kCapacity = 256;  ///< bytes including the terminating NUL
  char text[kCapacity] = {};

  bool empty() const { return text[0] == '\0'; }
  const char* c_str() const { return text; }
  void clear() { text[0] = '\0'; }
  /// printf-style; truncates silently at kCapacity - 1 characters.
  __attribute__((format(printf, 2, 3))) void set(const char* format, ...) {
    va_list args;
    va_start(args, format);
    std::vsnprintf(text, kCapacity, format, args);
    va_end(args);
  }
};

}  // namespace elbowcal::hal
