# Build helpers shared by every folder.
#
# relazy_add_folder(FOLDER): every immediate subfolder of FOLDER that holds .cpp files becomes a
# static library relazy_FOLDER_SUB (e.g. estimator/solver -> relazy_estimator_solver); a folder may
# add a `deps.cmake` next to its sources that calls
#   target_link_libraries(${RELAZY_MODULE} PUBLIC ...)
# to name what it needs. Header-only subfolders become INTERFACE libraries. FOLDER itself becomes
# the INTERFACE library relazy_FOLDER linking all of them.

function(relazy_add_module TARGET DIR)
  file(GLOB _srcs CONFIGURE_DEPENDS ${DIR}/*.cpp)
  if(_srcs)
    add_library(${TARGET} STATIC ${_srcs})
    target_compile_options(${TARGET} PRIVATE ${RELAZY_WARNINGS})
    target_link_libraries(${TARGET} PUBLIC relazy_msg Threads::Threads)
    set_target_properties(${TARGET} PROPERTIES POSITION_INDEPENDENT_CODE ON)
  else()
    add_library(${TARGET} INTERFACE)
    target_link_libraries(${TARGET} INTERFACE relazy_msg)
  endif()
  if(EXISTS ${DIR}/deps.cmake)
    set(RELAZY_MODULE ${TARGET})
    include(${DIR}/deps.cmake)
  endif()
endfunction()

function(relazy_add_folder FOLDER)
  add_library(relazy_${FOLDER} INTERFACE)
  file(GLOB _children LIST_DIRECTORIES true CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/${FOLDER}/*)
  list(SORT _children)
  foreach(_child ${_children})
    if(IS_DIRECTORY ${_child})
      file(GLOB _any CONFIGURE_DEPENDS ${_child}/*.cpp ${_child}/*.hpp)
      if(_any)
        get_filename_component(_name ${_child} NAME)
        relazy_add_module(relazy_${FOLDER}_${_name} ${_child})
        target_link_libraries(relazy_${FOLDER} INTERFACE relazy_${FOLDER}_${_name})
      endif()
    endif()
  endforeach()
endfunction()

# relazy_add_test_dir(DIR): every tests/ subfolder holding *_test.cpp files becomes one GoogleTest
# executable named test_<path_with_underscores> (tests/estimator/lie -> test_estimator_lie), linked
# against everything; a `deps.cmake` in the folder may add more.
function(relazy_add_test_dirs)
  file(GLOB_RECURSE _tests CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tests/*_test.cpp)
  set(_dirs "")
  foreach(_t ${_tests})
    get_filename_component(_d ${_t} DIRECTORY)
    list(APPEND _dirs ${_d})
  endforeach()
  list(REMOVE_DUPLICATES _dirs)
  foreach(_d ${_dirs})
    file(RELATIVE_PATH _rel ${CMAKE_SOURCE_DIR}/tests ${_d})
    string(REPLACE "/" "_" _name "test_${_rel}")
    file(GLOB _srcs CONFIGURE_DEPENDS ${_d}/*.cpp)
    add_executable(${_name} ${_srcs})
    target_compile_options(${_name} PRIVATE ${RELAZY_WARNINGS})
    target_compile_definitions(${_name} PRIVATE
      RELAZY_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
      RELAZY_BINARY_DIR="${CMAKE_BINARY_DIR}")
    target_link_libraries(${_name} PRIVATE relazy_test_support GTest::gtest GTest::gmock GTest::gtest_main)
    if(EXISTS ${_d}/deps.cmake)
      set(RELAZY_TEST ${_name})
      include(${_d}/deps.cmake)
    endif()
    # Each test runs in its own process (one ctest entry per test); tests read ../shared/data
    # through relazy::test::shared_data_dir() and skip with a message when it is absent.
    # The hardware-in-the-loop tests run relazy and relazy-sim in real time: alone, so that the
    # machine's two cores are not shared with another suite while they drive.
    set(_serial FALSE)
    if(_rel STREQUAL "hil")
      set(_serial TRUE)
    endif()
    gtest_discover_tests(${_name} DISCOVERY_TIMEOUT 60 WORKING_DIRECTORY ${CMAKE_SOURCE_DIR}
      PROPERTIES LABELS ${_rel} RUN_SERIAL ${_serial})
  endforeach()
endfunction()
