find_package(OpenCV REQUIRED)
target_link_libraries(${RELAZY_TEST} PRIVATE ${OpenCV_LIBS})
