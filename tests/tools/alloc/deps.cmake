# malloc_count_test.cpp preloads the allocation counter into a child process (tools/alloc).
add_dependencies(${RELAZY_TEST} relazy_malloc_count)
