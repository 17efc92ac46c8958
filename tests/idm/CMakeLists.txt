include(${CMAKE_CURRENT_LIST_DIR}/core_tests.cmake OPTIONAL)
include(${CMAKE_CURRENT_LIST_DIR}/torch_tests.cmake OPTIONAL)
# python/d2e_gidm.py (plain PyTorch, run by /usr/bin/python3) against d2e's logits on real FSL sequences
# built by owl; skipped where /usr/bin/python3 has no torch.
if(TARGET d2e_idm AND TARGET owl)
  d2e_add_test(NAME idm_python_test SOURCES ${CMAKE_CURRENT_LIST_DIR}/python_test.cpp LIBS d2e_idm LABELS idm)
  set_source_files_properties(${CMAKE_CURRENT_LIST_DIR}/python_test.cpp PROPERTIES
    COMPILE_OPTIONS "-Wno-unused-parameter;-Wno-deprecated-declarations;-Wno-missing-field-initializers")
  add_dependencies(idm_python_test owl)
endif()
