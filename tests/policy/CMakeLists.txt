if(TARGET owl AND TARGET d2e_policy)
  d2e_add_test(NAME policy_cli_test SOURCES cli_test.cpp LIBS d2e_sim d2e_data LABELS policy sim)
  add_dependencies(policy_cli_test owl)
endif()
