# hal/camera: OpenCV (rectification, remap, V4L2 capture), libpng (allocation-free PNG decoding into
# the frame pool), yaml-cpp (calibration files), librt (POSIX shared memory).
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio calib3d)
find_package(PNG REQUIRED)
find_package(yaml-cpp REQUIRED)
target_link_libraries(${RELAZY_MODULE} PUBLIC ${OpenCV_LIBS} PNG::PNG yaml-cpp rt)
target_include_directories(${RELAZY_MODULE} SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
