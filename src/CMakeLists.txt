# src/app: the runtime (threads, queues, mailboxes, config, modes). src/main.cpp: the relazy binary.
# Subcommands live in src/app/cli/*.cpp, one file per command group, each registering itself with
# RELAZY_REGISTER_COMMAND; they are compiled straight into the binary (an object library) so the
# registrations are never dropped by the linker.
find_package(CLI11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)
find_package(yaml-cpp REQUIRED)
pkg_check_modules(SYSTEMD REQUIRED IMPORTED_TARGET libsystemd)

file(GLOB RELAZY_APP_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/app/*.cpp)
add_library(relazy_app STATIC ${RELAZY_APP_SRCS})
target_compile_options(relazy_app PRIVATE ${RELAZY_WARNINGS})
target_link_libraries(relazy_app PUBLIC relazy_msg relazy_hal relazy_estimator relazy_control
  CLI11::CLI11 spdlog::spdlog fmt::fmt yaml-cpp PkgConfig::SYSTEMD Threads::Threads)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/app/deps.cmake)
  set(RELAZY_MODULE relazy_app)
  include(${CMAKE_CURRENT_SOURCE_DIR}/app/deps.cmake)
endif()

file(GLOB RELAZY_CLI_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/app/cli/*.cpp)
add_library(relazy_cli OBJECT ${RELAZY_CLI_SRCS})
target_compile_options(relazy_cli PRIVATE ${RELAZY_WARNINGS})
target_link_libraries(relazy_cli PUBLIC relazy_app)

add_executable(relazy main.cpp)
target_compile_definitions(relazy_cli PRIVATE RELAZY_VERSION_STRING="${PROJECT_VERSION}")
target_compile_options(relazy PRIVATE ${RELAZY_WARNINGS})
target_link_libraries(relazy PRIVATE relazy_cli relazy_app)
