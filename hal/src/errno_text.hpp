// Thread-safe errno text without heap (internal to hal/src).
#pragma once

#include <cstddef>
#include <cstring>

namespace elbowcal::hal::detail {

// strerror_r has two signatures (GNU returns char*, XSI returns int); accept both.
inline const char* errno_text_result(int /*xsi_result*/, const char* buffer) { return buffer; }
inline const char* errno_text_result(const char* gnu_result, const char* /*buffer*/) { return gnu_result; }

/// Text for err, e.g. "Remote I/O error"; points into buffer or to a static string.
inline const char* errno_text(int err, char* buffer, std::size_t size) {
  buffer[0] = '\0';
  return errno_text_result(strerror_r(err, buffer, size), buffer);
}

}  // namespace elbowcal::hal::detail
