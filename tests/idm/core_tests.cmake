# Tests of d2e_idm_core (no libtorch): evaluation, the inference loop over a scripted model, output.
if(TARGET d2e_idm_core)
  d2e_add_test(NAME idm_eval_test SOURCES ${CMAKE_CURRENT_LIST_DIR}/eval_test.cpp LIBS d2e_idm_core LABELS idm)
  d2e_add_test(NAME idm_labeler_test SOURCES ${CMAKE_CURRENT_LIST_DIR}/labeler_test.cpp
               LIBS d2e_idm_core d2e_mcap_tools LABELS idm)
  d2e_add_test(NAME idm_baseline_test SOURCES ${CMAKE_CURRENT_LIST_DIR}/baseline_test.cpp
               LIBS d2e_idm_core LABELS idm)
  d2e_add_test(NAME idm_screen_rate_test SOURCES ${CMAKE_CURRENT_LIST_DIR}/screen_rate_test.cpp
               LIBS d2e_idm_core LABELS idm)
  d2e_add_test(NAME idm_segments_test SOURCES ${CMAKE_CURRENT_LIST_DIR}/segments_test.cpp
               LIBS d2e_idm_core d2e_mcap_tools LABELS idm)
  if(TARGET owl)
    add_dependencies(idm_baseline_test owl)
    add_dependencies(idm_eval_test owl)
    add_dependencies(idm_labeler_test owl)
    add_dependencies(idm_segments_test owl)
  endif()
endif()
