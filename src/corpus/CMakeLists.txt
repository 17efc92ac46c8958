pkg_check_modules(D2E_XTST REQUIRED IMPORTED_TARGET xtst x11)

add_library(d2e_corpus
  profile.cpp
  player.cpp
  check.cpp
  episode.cpp
  corpus.cpp)
target_include_directories(d2e_corpus PUBLIC ${CMAKE_SOURCE_DIR}/src)
target_link_libraries(d2e_corpus
  PUBLIC d2e_capture d2e_media d2e_owa nlohmann_json::nlohmann_json fmt::fmt
  PRIVATE PkgConfig::D2E_XTST)
# Profiles shipped in the repository (used when D2E_CORPUS_PROFILES is not set).
target_compile_definitions(d2e_corpus PRIVATE D2E_SOURCE_PROFILES="${CMAKE_SOURCE_DIR}/corpus/profiles")
