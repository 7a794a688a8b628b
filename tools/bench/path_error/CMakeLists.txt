# path_error_bench: time per lazy GNSS path-tracking error evaluation (10 + 10 fixes), against a
# naive std::vector / dynamic-Eigen implementation of the same algorithm in the same process.
find_package(benchmark REQUIRED)
# The counting operator new of the test suites, to report allocations per evaluation.
add_executable(path_error_bench path_error_bench.cpp ${CMAKE_SOURCE_DIR}/tests/support/alloc_counter.cpp)
target_include_directories(path_error_bench PRIVATE ${CMAKE_SOURCE_DIR})
target_compile_options(path_error_bench PRIVATE ${RELAZY_WARNINGS})
target_link_libraries(path_error_bench PRIVATE relazy_estimator_gnss benchmark::benchmark)
