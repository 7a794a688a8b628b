# steady_state_alloc_test.cpp preloads the allocation counter into relazy (tools/alloc).
add_dependencies(${RELAZY_TEST} relazy_malloc_count)
