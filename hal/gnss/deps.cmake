# hal/gnss projects NovAtel BESTUTM back to latitude/longitude with GeographicLib (Debian
# libgeographiclib-dev ships no CMake package config, only the library).
find_library(RELAZY_GEOGRAPHICLIB GeographicLib REQUIRED)
target_link_libraries(${RELAZY_MODULE} PUBLIC ${RELAZY_GEOGRAPHICLIB})
