#pragma once
// Where the real sensor data of ../shared/data lives. Tests that need it skip with a message when
// it is absent:  RELAZY_REQUIRE_DATA("gnss/gpsd/nmea-rtk.log");
#include <gtest/gtest.h>

#include <string>

namespace relazy::test {

// $RELAZY_DATA_DIR if set, else <repo>/../shared/data. No trailing slash.
std::string shared_data_dir();
// shared_data_dir() + "/" + rel; empty when the file or folder does not exist.
std::string shared_data_path(const std::string& rel);

}  // namespace relazy::test

#define RELAZY_REQUIRE_DATA(rel)                                                          \
  do {                                                                                    \
    if (::relazy::test::shared_data_path(rel).empty())                                    \
      GTEST_SKIP() << "real data " << (rel) << " not found under "                        \
                   << ::relazy::test::shared_data_dir() << " (set RELAZY_DATA_DIR)";       \
  } while (0)
