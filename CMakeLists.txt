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

# Sanitizer builds (`make tsan`, `make asan`; tools/sanitize/run.sh): the whole tree, so the
# executables the hardware-in-the-loop tests start are instrumented too.
set(RELAZY_SANITIZE "" CACHE STRING "thread (TSan) | address (ASan + UBSan) | empty: none")
if(RELAZY_SANITIZE STREQUAL "thread")
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
elseif(RELAZY_SANITIZE STREQUAL "address")
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
elseif(NOT RELAZY_SANITIZE STREQUAL "")
  message(FATAL_ERROR "RELAZY_SANITIZE must be thread, address or empty, not ${RELAZY_SANITIZE}")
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
if(RELAZY_SANITIZE STREQUAL "thread")
  # The shm frame ring is a seqlock between two processes over shared memory (fences pair with
  # the other process's, which TSan cannot see at all); GCC's -Wtsan says so about every fence.
  # TSan checks everything else; the ring's own tests run under ASan instead.
  set_source_files_properties(hal/camera/shm_ring.cpp PROPERTIES COMPILE_OPTIONS -Wno-tsan)
endif()
relazy_add_folder(control)
add_subdirectory(src)
add_subdirectory(tools)

if(RELAZY_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
