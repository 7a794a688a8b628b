find_package(GTest REQUIRED)
include(GoogleTest)

# Shared by every suite: where ../shared/data is, and a counting global operator new (an object
# library, so the replacement is always linked) for the "no allocation after warm-up" tests, and
# the KITTI file readers (support/kitti.hpp).
add_library(relazy_test_support OBJECT support/shared_data.cpp support/alloc_counter.cpp
  support/kitti.cpp)
target_include_directories(relazy_test_support PUBLIC ${CMAKE_SOURCE_DIR})
target_compile_definitions(relazy_test_support PRIVATE RELAZY_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
target_link_libraries(relazy_test_support PUBLIC relazy_app relazy_hal relazy_estimator
  relazy_control GTest::gtest)

relazy_add_test_dirs()
