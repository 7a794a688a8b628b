# libFuzzer targets, built on their own with clang (not part of the main build):
#   cmake -S tests/fuzz -B build-fuzz -DCMAKE_CXX_COMPILER=clang++ && cmake --build build-fuzz -j2
#   build-fuzz/gnss_fuzz -max_total_time=60 build-fuzz/corpus-gnss ../shared/data/gnss/gpsd
# (tests/fuzz/run.sh does this for every target.) The same inputs are replayed with a fixed seed
# in the normal test suite (tests/hal/gnss/fuzz_replay_test.cpp).
cmake_minimum_required(VERSION 3.25)
project(relazy_fuzz CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "the fuzz targets need clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++")
endif()
get_filename_component(RELAZY_ROOT ${CMAKE_CURRENT_SOURCE_DIR}/../.. ABSOLUTE)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_library(RELAZY_GEOGRAPHICLIB GeographicLib REQUIRED)
set(SAN -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -g -O1)
file(GLOB GNSS_SRCS ${RELAZY_ROOT}/hal/gnss/*.cpp)
add_executable(gnss_fuzz gnss_fuzz.cpp ${GNSS_SRCS} ${RELAZY_ROOT}/estimator/gnss/utm.cpp)
target_include_directories(gnss_fuzz PRIVATE ${RELAZY_ROOT})
target_compile_options(gnss_fuzz PRIVATE ${SAN} -Wall -Wextra)
target_link_options(gnss_fuzz PRIVATE ${SAN})
target_link_libraries(gnss_fuzz PRIVATE ${RELAZY_GEOGRAPHICLIB} Eigen3::Eigen)
