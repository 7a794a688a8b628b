# input_log_bench: the input log's costs per 10 Hz KITTI-size stereo frame (1226x370): CRC-32
# against zlib's, recording (copy + CRC + writev) against a bare write(2) of the same bytes, and
# reading back against a bare fread.
find_package(benchmark REQUIRED)
add_executable(input_log_bench input_log_bench.cpp)
target_compile_options(input_log_bench PRIVATE ${RELAZY_WARNINGS})
target_link_libraries(input_log_bench PRIVATE relazy_app benchmark::benchmark)
