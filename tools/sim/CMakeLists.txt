# tools/sim: the simulator's building blocks. relazy_sim_drive is the CiA 402 drive emulator
# (device side on any CanBus), used by the control tests and by the future relazy-sim binary.
add_library(relazy_sim_drive STATIC drive_emulator.cpp)
target_compile_options(relazy_sim_drive PRIVATE ${RELAZY_WARNINGS})
target_link_libraries(relazy_sim_drive PUBLIC relazy_control_drive relazy_hal_can relazy_msg)

# relazy-sim: the world (scenario, plant, GNSS, camera renderer) and the executable.
add_subdirectory(world)
add_subdirectory(app)
