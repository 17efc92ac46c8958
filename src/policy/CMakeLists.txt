# d2e_policy: the openvla-oft style policy for the sim tasks (libtorch; built only when libtorch is found).
if(NOT Torch_FOUND)
  message(STATUS "d2e_policy: libtorch not found (set Torch_DIR); the sim policy is not built")
  return()
endif()
add_library(d2e_policy policy.cpp)
target_include_directories(d2e_policy PUBLIC ${CMAKE_SOURCE_DIR}/src)
target_link_libraries(d2e_policy PUBLIC d2e_sim PRIVATE ${TORCH_LIBRARIES} nlohmann_json::nlohmann_json fmt::fmt)
set_source_files_properties(policy.cpp PROPERTIES COMPILE_OPTIONS "-Wno-unused-parameter;-Wno-deprecated-declarations")
