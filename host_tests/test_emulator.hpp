// What the tests need to know when they run under an emulator (cross builds: qemu-user through
// CMAKE_CROSSCOMPILING_EMULATOR, docs/cross.md). host_tests/CMakeLists.txt defines, for every test:
//   ELBOWCAL_TEST_EMULATOR  the emulator command, words separated by single spaces
//                           ("qemu-aarch64 -L /usr/aarch64-linux-gnu"); "" on host builds;
//   ELBOWCAL_TEST_SLOWDOWN  how much slower the emulated CPU is (integer, 1 on host builds).
// Tests that start the built programs put the emulator in front of them (there may be no binfmt_misc
// registration for qemu, as in containers); tests that depend on wall-clock time or do much work scale
// their deadlines or iteration counts with slowdown(). The environment variable ELBOWCAL_TEST_SLOWDOWN
// (a positive integer) overrides the compiled-in factor.
#pragma once

#include <cstdlib>
#include <string>
#include <vector>

#ifndef ELBOWCAL_TEST_EMULATOR
#define ELBOWCAL_TEST_EMULATOR ""
#endif
#ifndef ELBOWCAL_TEST_SLOWDOWN
#define ELBOWCAL_TEST_SLOWDOWN 1
#endif

namespace elbowcal::test {

/// The emulator's command words; empty on host builds.
inline std::vector<std::string> emulator_argv() {
  std::vector<std::string> words;
  std::string word;
  for (const char* p = ELBOWCAL_TEST_EMULATOR;; ++p) {
    if (*p == ' ' || *p == '\0') {
      if (!word.empty()) words.push_back(word);
      word.clear();
      if (*p == '\0') break;
    } else {
      word += *p;
    }
  }
  return words;
}

inline bool under_emulator() { return !emulator_argv().empty(); }

/// `args` to run a built program of this build: the emulator's words first, if any (posix_spawn).
inline std::vector<std::string> with_emulator(const std::vector<std::string>& args) {
  std::vector<std::string> out = emulator_argv();
  out.insert(out.end(), args.begin(), args.end());
  return out;
}

/// POSIX shell quoting ('...', with ' as '\'').
inline std::string shell_quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) {
    if (c == '\'') {
      out += "'\\''";
    } else {
      out += c;
    }
  }
  return out + "'";
}

/// The emulator as a shell command prefix ("'qemu-aarch64' '-L' '/usr/aarch64-linux-gnu' "), or "" on
/// host builds: for std::system command lines that run a built program.
inline std::string emulator_prefix() {
  std::string out;
  for (const std::string& w : emulator_argv()) out += shell_quote(w) + " ";
  return out;
}

/// The emulated CPU's slowdown factor (>= 1): 1 on host builds.
inline int slowdown() {
  if (const char* env = std::getenv("ELBOWCAL_TEST_SLOWDOWN")) {
    const long v = std::strtol(env, nullptr, 10);
    if (v >= 1) return static_cast<int>(v);
  }
  return ELBOWCAL_TEST_SLOWDOWN >= 1 ? ELBOWCAL_TEST_SLOWDOWN : 1;
}

}  // namespace elbowcal::test
