if(TARGET d2e_policy)
  add_executable(policy_bench policy_bench.cpp)
  target_link_libraries(policy_bench PRIVATE d2e_policy d2e_sim nlohmann_json::nlohmann_json fmt::fmt)
endif()
