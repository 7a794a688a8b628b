# relazy-map: inspect and export relazy maps (info, export --format csv|geojson).
find_package(CLI11 REQUIRED)
add_library(relazy_map_report STATIC map_report.cpp)
target_compile_options(relazy_map_report PRIVATE ${RELAZY_WARNINGS})
target_link_libraries(relazy_map_report PUBLIC relazy_estimator_map relazy_estimator_gnss
  relazy_app)
add_executable(relazy-map main.cpp)
target_compile_options(relazy-map PRIVATE ${RELAZY_WARNINGS})
target_link_libraries(relazy-map PRIVATE relazy_map_report CLI11::CLI11)
