# motor_bench: motor-loop period jitter at 50 Hz (against a bare clock_nanosleep loop in the same
# process) and the latency from a new estimate to the RPDO that reflects it.
find_package(benchmark REQUIRED)
add_executable(motor_bench motor_bench.cpp)
target_compile_options(motor_bench PRIVATE ${RELAZY_WARNINGS})
target_link_libraries(motor_bench PRIVATE relazy_app relazy_sim_drive benchmark::benchmark)
