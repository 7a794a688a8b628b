cmake_minimum_required(VERSION 3.25)
project(relazy VERSION 0.1.0 LANGUAGES C CXX)

# relazy: one CMake project; each top-level folder is a library target of the same name
# (relazy_msg, relazy_app, relazy_hal, relazy_estimator, relazy_control, relazy_tools), built from
# one static library per module subfolder so a module compiles and tests on its own.
# The include path is the repository root: #include "estimator/solver/dogleg.hpp".

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
# RelWithDebInfo with full optimisation: the solver and vision front end are measured in this build.
set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O2 -g -DNDEBUG")
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

option(RELAZY_BUILD_TESTS "Build the GoogleTest suites" ON)
option(RELAZY_BUILD_BENCH "Build the benchmarks in tools/bench" ON)

find_package(Threads REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(PkgConfig REQUIRED)
include(cmake/relazy.cmake)

# Warnings are errors on our code only (dependencies' headers are SYSTEM).
set(RELAZY_WARNINGS -Wall -Wextra -Werror -Wno-psabi)

add_library(relazy_msg INTERFACE)
target_include_directories(relazy_msg INTERFACE ${CMAKE_SOURCE_DIR})
target_link_libraries(relazy_msg INTERFACE Eigen3::Eigen)

relazy_add_folder(estimator)
relazy_add_folder(hal)
relazy_add_folder(control)
add_subdirectory(src)
add_subdirectory(tools)

if(RELAZY_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
