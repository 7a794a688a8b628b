# vision_bench: per-frame time of the stereo VO front end on the KITTI 06 frames (median, p99 and
# the stage breakdown), against OpenCV's ORB (detectAndCompute on both images) in the same process.
find_package(benchmark REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgcodecs features2d)
add_executable(vision_bench vision_bench.cpp ${CMAKE_SOURCE_DIR}/tests/support/alloc_counter.cpp)
target_include_directories(vision_bench PRIVATE ${CMAKE_SOURCE_DIR})
target_include_directories(vision_bench SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_compile_options(vision_bench PRIVATE ${RELAZY_WARNINGS})
target_compile_definitions(vision_bench PRIVATE RELAZY_SOURCE_DIR_BENCH="${CMAKE_SOURCE_DIR}")
target_link_libraries(vision_bench PRIVATE relazy_estimator_vision ${OpenCV_LIBS} benchmark::benchmark)
