# d2e_view: `owl view`, a local web viewer (HTTP server, JSON API, the static page embedded).
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)

# The page (web/*) is compiled into the library: embed.cmake writes one C++ array per file.
file(GLOB D2E_VIEW_ASSETS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/web/*)
set(D2E_VIEW_ASSETS_CPP ${CMAKE_CURRENT_BINARY_DIR}/assets_data.cpp)
add_custom_command(
  OUTPUT ${D2E_VIEW_ASSETS_CPP}
  COMMAND ${CMAKE_COMMAND} -DOUT=${D2E_VIEW_ASSETS_CPP} -DDIR=${CMAKE_CURRENT_SOURCE_DIR}/web
          -P ${CMAKE_CURRENT_SOURCE_DIR}/embed.cmake
  DEPENDS ${D2E_VIEW_ASSETS} ${CMAKE_CURRENT_SOURCE_DIR}/embed.cmake
  COMMENT "Embedding the owl view page")

add_library(d2e_view
  paths.cpp
  http_util.cpp
  front.cpp
  recording.cpp
  video.cpp
  datasets.cpp
  server.cpp
  ${D2E_VIEW_ASSETS_CPP})
target_include_directories(d2e_view PUBLIC ${CMAKE_SOURCE_DIR}/src)
target_link_libraries(d2e_view
  PUBLIC d2e_util
  PRIVATE PkgConfig::HTTPLIB d2e_owa d2e_mcap_tools d2e_media d2e_idm_core d2e_data fmt::fmt
          nlohmann_json::nlohmann_json)
target_compile_definitions(d2e_view PRIVATE D2E_VERSION="${PROJECT_VERSION}")
