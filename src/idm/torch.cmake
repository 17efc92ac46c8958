# d2e_idm: the libtorch Generalist-IDM (model, training, checkpoints, safetensors, inference).
# Any libtorch works (Debian's CPU libtorch-dev 1.13 by default; point Torch_DIR at a CUDA build
# of libtorch to enable --device cuda). c10d's ProcessGroupGloo (CPU) or ProcessGroupNCCL (CUDA
# libtorch) is used for data parallelism.
if(NOT Torch_FOUND)
  message(STATUS "d2e_idm: libtorch not found (set Torch_DIR); the IDM model is not built")
  return()
endif()
add_library(d2e_idm
  ${CMAKE_CURRENT_LIST_DIR}/config.cpp
  ${CMAKE_CURRENT_LIST_DIR}/tokens.cpp
  ${CMAKE_CURRENT_LIST_DIR}/safetensors.cpp
  ${CMAKE_CURRENT_LIST_DIR}/model.cpp
  ${CMAKE_CURRENT_LIST_DIR}/train.cpp
  ${CMAKE_CURRENT_LIST_DIR}/inference.cpp)
target_include_directories(d2e_idm PUBLIC ${CMAKE_SOURCE_DIR}/src)
target_link_libraries(d2e_idm PUBLIC d2e_data d2e_util nlohmann_json::nlohmann_json fmt::fmt ${TORCH_LIBRARIES})
if(TARGET d2e_idm_core)
  target_link_libraries(d2e_idm PUBLIC d2e_idm_core)
endif()
# c10d's Gloo process group is declared only under USE_C10D_GLOO (libtorch_cpu exports it).
if(EXISTS "${TORCH_INSTALL_PREFIX}/include/torch/csrc/distributed/c10d/ProcessGroupGloo.hpp"
   OR EXISTS "/usr/include/torch/csrc/distributed/c10d/ProcessGroupGloo.hpp")
  target_compile_definitions(d2e_idm PRIVATE USE_C10D_GLOO D2E_IDM_HAVE_GLOO=1)
endif()
# NCCL's process group exists only in a CUDA libtorch (TorchConfig sets TORCH_CUDA_LIBRARIES there);
# Debian's CPU libtorch ships the header but not the library, so the header alone is not enough.
if(TORCH_CUDA_LIBRARIES AND EXISTS "${TORCH_INSTALL_PREFIX}/include/torch/csrc/distributed/c10d/ProcessGroupNCCL.hpp")
  target_compile_definitions(d2e_idm PRIVATE USE_C10D_NCCL D2E_IDM_HAVE_NCCL=1)
  message(STATUS "d2e_idm: CUDA libtorch, c10d NCCL enabled for --device cuda")
endif()
# libtorch headers are noisy under the project's warnings.
set_source_files_properties(
  ${CMAKE_CURRENT_LIST_DIR}/model.cpp ${CMAKE_CURRENT_LIST_DIR}/train.cpp ${CMAKE_CURRENT_LIST_DIR}/inference.cpp
  PROPERTIES COMPILE_OPTIONS "-Wno-unused-parameter;-Wno-deprecated-declarations;-Wno-error")
