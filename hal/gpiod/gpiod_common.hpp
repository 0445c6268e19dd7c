// Shared by gpiod_v1.cpp and gpiod_v2.cpp (internal).
#pragma once

#include <cstdio>

namespace elbowcal::hal::detail {

/// "/dev/gpiochip0 line 17" from the chip as given and the offset.
inline void gpio_line_name(char* out, std::size_t size, const char* chip, unsigned offset) {
  std::snprintf(out, size, "%s line %u", chip, offset);
}

}  // namespace elbowcal::hal::detail
