find_package(GTest REQUIRED)
include(GoogleTest)

# Shared by every suite: where ../shared/data is, and a counting global operator new (an object
# library, so the replacement is always linked) for the "no allocation after warm-up" tests, and
# the KITTI file readers (support/kitti.hpp).
add_library(relazy_test_support OBJECT support/shared_data.cpp support/alloc_counter.cpp
  support/kitti.cpp)
target_include_directories(relazy_test_support PUBLIC ${CMAKE_SOURCE_DIR})
target_compile_definitions(relazy_test_support PRIVATE RELAZY_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
target_link_libraries(relazy_test_support PUBLIC relazy_app relazy_hal relazy_estimator
  relazy_control GTest::gtest)

relazy_add_test_dirs()

# The SocketCAN suites on a real kernel CAN stack: tools/vm/vcan-test.sh boots Debian's kernel
# under qemu (TCG) with vcan0/vcan1 and runs them against this build. Skipped, saying so, where
# qemu is not installed (exit 77); a VM that does not boot or a failing test fails it.
add_test(NAME vcan_vm COMMAND bash ${CMAKE_SOURCE_DIR}/tools/vm/vcan-test.sh ${CMAKE_BINARY_DIR})
set_tests_properties(vcan_vm PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600 LABELS vm
  RUN_SERIAL TRUE ENVIRONMENT RELAZY_VM_BENCH=0)

# The documentation's examples (tests/docs/README.md): README.md's and the scenarios README's code
# blocks run as written, the tools table against `relazy --help`, every option's default in its
# --help. docs_sim_examples runs relazy-sim in real time: alone, like the HIL tests.
add_test(NAME docs_examples COMMAND /usr/bin/python3 ${CMAKE_SOURCE_DIR}/tests/docs/run_examples.py
  --source ${CMAKE_SOURCE_DIR} --build ${CMAKE_BINARY_DIR} --kinds static,run)
set_tests_properties(docs_examples PROPERTIES TIMEOUT 300 LABELS docs)
add_test(NAME docs_sim_examples COMMAND /usr/bin/python3
  ${CMAKE_SOURCE_DIR}/tests/docs/run_examples.py --source ${CMAKE_SOURCE_DIR}
  --build ${CMAKE_BINARY_DIR} --kinds shells)
set_tests_properties(docs_sim_examples PROPERTIES TIMEOUT 300 LABELS docs RUN_SERIAL TRUE)
