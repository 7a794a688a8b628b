# tools/alloc: librelazy_malloc_count.so, the LD_PRELOAD allocation counter (malloc_count.cpp says
# what it counts and how to read its report); tests/hil/steady_state_alloc_test.cpp runs relazy
# under it. Built next to the relazy binary: build/librelazy_malloc_count.so.
add_library(relazy_malloc_count SHARED malloc_count.cpp)
target_compile_options(relazy_malloc_count PRIVATE ${RELAZY_WARNINGS} -fno-exceptions)
target_link_libraries(relazy_malloc_count PRIVATE ${CMAKE_DL_LIBS})
set_target_properties(relazy_malloc_count PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
