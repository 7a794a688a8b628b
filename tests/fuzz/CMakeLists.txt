# libFuzzer targets, built on their own with clang (not part of the main build):
#   cmake -S tests/fuzz -B build-fuzz -DCMAKE_CXX_COMPILER=clang++ && cmake --build build-fuzz -j2
#   build-fuzz/config_fuzz -max_total_time=60 build-fuzz/corpus-config
# tests/fuzz/run.sh (`make fuzz`) builds and runs every target with its seeds. The same bodies
# (tests/fuzz/*_body.hpp) are replayed with g++ in the normal test suite: the committed crashers in
# tests/fuzz/regressions/<target>/ and fixed-seed mutations of the seeds (tests/fuzz_replay, and
# tests/hal/gnss/fuzz_replay_test.cpp for the GNSS chain).
cmake_minimum_required(VERSION 3.25)
project(relazy_fuzz C CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "the fuzz targets need clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++")
endif()
find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()
get_filename_component(RELAZY_ROOT ${CMAKE_CURRENT_SOURCE_DIR}/../.. ABSOLUTE)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_library(RELAZY_GEOGRAPHICLIB GeographicLib REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio calib3d)
find_package(PNG REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(ZLIB REQUIRED)

# Project code: instrumented for coverage (fuzzer-no-link) and checked by ASan + UBSan.
set(SAN -fsanitize=address,undefined -fno-sanitize-recover=undefined -g -O1)
set(COV -fsanitize=fuzzer-no-link)

function(relazy_fuzz_module NAME)
  add_library(${NAME} STATIC ${ARGN})
  target_include_directories(${NAME} PUBLIC ${RELAZY_ROOT})
  target_include_directories(${NAME} SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
  target_compile_options(${NAME} PRIVATE ${SAN} ${COV} -Wall -Wextra)
  target_link_libraries(${NAME} PUBLIC Eigen3::Eigen)
endfunction()

file(GLOB GNSS_SRCS ${RELAZY_ROOT}/hal/gnss/*.cpp)
relazy_fuzz_module(fz_gnss ${GNSS_SRCS} ${RELAZY_ROOT}/estimator/gnss/utm.cpp)
target_link_libraries(fz_gnss PUBLIC ${RELAZY_GEOGRAPHICLIB})
file(GLOB CAN_SRCS ${RELAZY_ROOT}/hal/can/*.cpp)
relazy_fuzz_module(fz_can ${CAN_SRCS})
file(GLOB DRIVE_SRCS ${RELAZY_ROOT}/control/drive/*.cpp)
relazy_fuzz_module(fz_drive ${DRIVE_SRCS})
relazy_fuzz_module(fz_input_log ${RELAZY_ROOT}/src/app/input_log.cpp)
relazy_fuzz_module(fz_config ${RELAZY_ROOT}/src/app/config.cpp)
target_link_libraries(fz_config PUBLIC yaml-cpp)
file(GLOB CAMERA_SRCS ${RELAZY_ROOT}/hal/camera/*.cpp)
relazy_fuzz_module(fz_camera ${CAMERA_SRCS})
target_link_libraries(fz_camera PUBLIC ${OpenCV_LIBS} PNG::PNG yaml-cpp rt)
file(GLOB MAP_SRCS ${RELAZY_ROOT}/estimator/map/*.cpp)
relazy_fuzz_module(fz_map ${MAP_SRCS})
target_link_libraries(fz_map PUBLIC SQLite::SQLite3 ZLIB::ZLIB)

# The GNSS chain keeps its own entry point (gnss_fuzz.cpp).
add_executable(gnss_fuzz gnss_fuzz.cpp)
target_compile_options(gnss_fuzz PRIVATE -fsanitize=fuzzer ${SAN} -Wall -Wextra)
target_link_options(gnss_fuzz PRIVATE -fsanitize=fuzzer ${SAN})
target_link_libraries(gnss_fuzz PRIVATE fz_gnss)

# relazy_fuzz_target(NAME MODULE): NAME_fuzz from fuzz_main.cpp and NAME_body.hpp.
function(relazy_fuzz_target NAME MODULE)
  add_executable(${NAME}_fuzz fuzz_main.cpp)
  target_compile_definitions(${NAME}_fuzz PRIVATE
    RELAZY_FUZZ_BODY="tests/fuzz/${NAME}_body.hpp"
    RELAZY_FUZZ_ONE=${NAME}_fuzz_one
    RELAZY_FUZZ_SEEDS=${NAME}_seeds
    RELAZY_SOURCE_DIR="${RELAZY_ROOT}")
  target_compile_options(${NAME}_fuzz PRIVATE -fsanitize=fuzzer ${SAN} -Wall -Wextra)
  target_link_options(${NAME}_fuzz PRIVATE -fsanitize=fuzzer ${SAN})
  target_link_libraries(${NAME}_fuzz PRIVATE ${MODULE})
endfunction()

relazy_fuzz_target(cannelloni fz_can)
relazy_fuzz_target(can_text fz_can)
relazy_fuzz_target(cia402 fz_drive)
relazy_fuzz_target(input_log fz_input_log)
relazy_fuzz_target(map fz_map)
relazy_fuzz_target(config fz_config)
relazy_fuzz_target(calibration fz_camera)
relazy_fuzz_target(shm_ring fz_camera)
relazy_fuzz_target(png fz_camera)
