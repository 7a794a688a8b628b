# tools/: benchmarks (tools/bench), the simulator (tools/sim), relazy-map and scripts.
# Each subfolder with its own CMakeLists.txt is added here.
file(GLOB _tool_dirs LIST_DIRECTORIES true CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*)
list(SORT _tool_dirs)
foreach(_d ${_tool_dirs})
  if(IS_DIRECTORY ${_d} AND EXISTS ${_d}/CMakeLists.txt)
    add_subdirectory(${_d})
  endif()
endforeach()
