# relazy_sim_world: the simulated world of relazy-sim — scenario files, the taught route and its
# autopilot, the skid-steer plant, the GNSS receiver and its pseudo-terminal, the stereo renderer.
find_package(yaml-cpp REQUIRED)
find_library(RELAZY_SIM_GEOGRAPHICLIB GeographicLib REQUIRED)
file(GLOB _sim_world_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(relazy_sim_world STATIC ${_sim_world_srcs})
target_compile_options(relazy_sim_world PRIVATE ${RELAZY_WARNINGS})
target_link_libraries(relazy_sim_world PUBLIC relazy_msg relazy_hal_camera relazy_hal_can relazy_sim_drive yaml-cpp
  ${RELAZY_SIM_GEOGRAPHICLIB} util)
