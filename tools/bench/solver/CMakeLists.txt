# build/solver_bench: relazy's solver against Ceres 2.1 on the same problems (tools/bench/solver).
# Ceres is the baseline only: it links this executable and nothing else.
find_package(benchmark REQUIRED)
find_package(Ceres REQUIRED)
add_executable(solver_bench solver_bench.cpp ceres_side.cpp relazy_side.cpp)
target_compile_options(solver_bench PRIVATE ${RELAZY_WARNINGS})
target_include_directories(solver_bench PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(solver_bench PRIVATE relazy_estimator benchmark::benchmark Ceres::ceres)
