if(TARGET owl AND TARGET d2e_policy)
  # libtorch: the test reads policy.pt's tensors (torch::serialize::InputArchive)
  d2e_add_test(NAME policy_cli_test SOURCES cli_test.cpp LIBS d2e_sim d2e_data d2e_policy ${TORCH_LIBRARIES}
               LABELS policy sim)
  set_source_files_properties(cli_test.cpp PROPERTIES
    COMPILE_OPTIONS "-Wno-unused-parameter;-Wno-deprecated-declarations;-Wno-missing-field-initializers")
  add_dependencies(policy_cli_test owl)
endif()
if(TARGET d2e_policy)
  d2e_add_test(NAME policy_sampling_test SOURCES sampling_test.cpp LIBS d2e_policy LABELS policy)
  d2e_add_test(NAME policy_augment_test SOURCES augment_test.cpp LIBS d2e_policy LABELS policy)
endif()
if(TARGET owl AND TARGET d2e_policy)
  # Issue 26 item 1: the oracle must solve reach >= 95 % (about 2 minutes: label slow).
  d2e_add_test(NAME policy_oracle_test SOURCES oracle_test.cpp LIBS nlohmann_json::nlohmann_json LABELS policy sim slow)
  add_dependencies(policy_oracle_test owl)
endif()
