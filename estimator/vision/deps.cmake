# estimator/vision: OpenCV for FAST corners and image filtering; Eigen for geometry.
find_package(OpenCV REQUIRED COMPONENTS core imgproc features2d)
target_include_directories(${RELAZY_MODULE} SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
target_link_libraries(${RELAZY_MODULE} PUBLIC ${OpenCV_LIBS})
target_link_libraries(${RELAZY_MODULE} PUBLIC relazy_estimator_lie)
target_link_libraries(${RELAZY_MODULE} PUBLIC relazy_estimator_solver)
