# estimator/solver uses the Lie groups (poses, stereo and pose cost terms).
target_link_libraries(${RELAZY_MODULE} PUBLIC relazy_estimator_lie)
# CHOLMOD: the sparse backend (cholmod_*) and the large reduced camera system of schur_*.
list(APPEND CMAKE_MODULE_PATH ${CMAKE_SOURCE_DIR}/cmake)
find_package(CHOLMOD REQUIRED)
target_link_libraries(${RELAZY_MODULE} PUBLIC CHOLMOD::CHOLMOD)
