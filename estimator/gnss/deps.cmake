# The path-tracking error's cost term: SE(3) (header-only) and the solver's cost-term interface.
target_link_libraries(${RELAZY_MODULE} PUBLIC relazy_estimator_lie relazy_estimator_solver)
# The UTM projection (utm.cpp): GeographicLib. Debian's libgeographiclib-dev ships no CMake
# package config, only the library.
find_library(RELAZY_GEOGRAPHICLIB GeographicLib REQUIRED)
target_link_libraries(${RELAZY_MODULE} PUBLIC ${RELAZY_GEOGRAPHICLIB})
