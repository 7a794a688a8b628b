# tools/bench: one benchmark per subfolder (tools/bench/<name>/CMakeLists.txt builds
# build/<name>_bench); each prints ratios against its own in-process baseline.
if(NOT RELAZY_BUILD_BENCH)
  return()
endif()
file(GLOB _bench_dirs LIST_DIRECTORIES true CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*)
list(SORT _bench_dirs)
foreach(_d ${_bench_dirs})
  if(IS_DIRECTORY ${_d} AND EXISTS ${_d}/CMakeLists.txt)
    add_subdirectory(${_d})
  endif()
endforeach()
