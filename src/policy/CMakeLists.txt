# d2e_policy: the openvla-oft style policy for the sim tasks, on a Generalist-IDM backbone (d2e_idm; libtorch).
# Built only when libtorch is found (d2e_idm exists then).
if(NOT Torch_FOUND OR NOT TARGET d2e_idm)
  message(STATUS "d2e_policy: libtorch not found (set Torch_DIR); the sim policy is not built")
  return()
endif()
add_library(d2e_policy policy.cpp)
target_include_directories(d2e_policy PUBLIC ${CMAKE_SOURCE_DIR}/src)
target_link_libraries(d2e_policy PUBLIC d2e_sim PRIVATE d2e_idm d2e_data ${TORCH_LIBRARIES} nlohmann_json::nlohmann_json fmt::fmt)
set_source_files_properties(policy.cpp PROPERTIES COMPILE_OPTIONS "-Wno-unused-parameter;-Wno-deprecated-declarations")
