# estimator/map: SQLite (the map file), zlib (CRC-32 of every stored row), estimator/lie (edges).
find_package(SQLite3 REQUIRED)
find_package(ZLIB REQUIRED)
target_link_libraries(${RELAZY_MODULE} PUBLIC relazy_estimator_lie SQLite::SQLite3 ZLIB::ZLIB)
