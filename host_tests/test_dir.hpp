// A fresh directory for one test, named after the process and the running test so that parallel
// CTest runs never share one: <tmp>/<prefix><pid>_<test name>. Remove it in TearDown.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <string>

namespace elbowcal::test {

inline std::filesystem::path make_test_dir(const char* prefix) {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name(prefix);
  name += std::to_string(::getpid());
  name += '_';
  name += info ? info->name() : "no_test";
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

}  // namespace elbowcal::test
