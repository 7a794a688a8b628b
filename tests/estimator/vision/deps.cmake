# The vision tests read the dataset images directly with OpenCV's codecs (and compare with its
# FAST).
find_package(OpenCV REQUIRED COMPONENTS core imgcodecs imgproc calib3d features2d)
target_include_directories(${RELAZY_TEST} SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(${RELAZY_TEST} PRIVATE ${OpenCV_LIBS})
