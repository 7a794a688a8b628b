# relazy-sim: the simulated robot (DESIGN.md section 1, "Simulate").
find_package(CLI11 REQUIRED)
add_executable(relazy-sim relazy_sim.cpp)
target_compile_options(relazy-sim PRIVATE ${RELAZY_WARNINGS})
target_link_libraries(relazy-sim PRIVATE relazy_sim_world CLI11::CLI11)
