# d2e_idm_core: IDM inference loop (Algorithm 1), timestamp unwrapping, pseudo-label output,
# evaluation metrics and plots. No libtorch: models come in through idm/inference_model.hpp.
add_library(d2e_idm_core
  ${CMAKE_CURRENT_LIST_DIR}/eval.cpp
  ${CMAKE_CURRENT_LIST_DIR}/plot.cpp
  ${CMAKE_CURRENT_LIST_DIR}/labeler.cpp
  ${CMAKE_CURRENT_LIST_DIR}/scripted_model.cpp
  ${CMAKE_CURRENT_LIST_DIR}/label_batch.cpp
  ${CMAKE_CURRENT_LIST_DIR}/baseline.cpp
)
target_include_directories(d2e_idm_core PUBLIC ${CMAKE_SOURCE_DIR}/src)
# FFTW (libfftw3-dev) computes the motion baseline's phase correlation.
find_package(PkgConfig REQUIRED)
pkg_check_modules(FFTW3 REQUIRED IMPORTED_TARGET fftw3)
target_link_libraries(d2e_idm_core PRIVATE PkgConfig::FFTW3)
target_link_libraries(d2e_idm_core PUBLIC d2e_data d2e_owa d2e_media d2e_util fmt::fmt nlohmann_json::nlohmann_json)
target_compile_definitions(d2e_idm_core PRIVATE D2E_VERSION="${PROJECT_VERSION}")
