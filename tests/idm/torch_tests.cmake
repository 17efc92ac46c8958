# Tests of d2e_idm (the libtorch model). model_test includes libtorch; train_test drives owl.
if(TARGET d2e_idm)
  d2e_add_test(NAME idm_model_test SOURCES ${CMAKE_CURRENT_LIST_DIR}/model_test.cpp LIBS d2e_idm LABELS idm)
  set_source_files_properties(${CMAKE_CURRENT_LIST_DIR}/model_test.cpp PROPERTIES
    COMPILE_OPTIONS "-Wno-unused-parameter;-Wno-deprecated-declarations;-Wno-missing-field-initializers")
  # The paper-sized (internvl3-1b) forward+backward: ~1 min and ~12 GB, so slow.
  add_test(NAME idm.internvl3_1b_forward_backward
    COMMAND idm_model_test --gtest_also_run_disabled_tests --gtest_filter=IdmModel.DISABLED_InternVL3_1B_ForwardBackward
    WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
  set_tests_properties(idm.internvl3_1b_forward_backward PROPERTIES LABELS "idm;slow")
  if(TARGET owl)
    d2e_add_test(NAME idm_train_test SOURCES ${CMAKE_CURRENT_LIST_DIR}/train_test.cpp LIBS d2e_idm LABELS idm)
    add_dependencies(idm_train_test owl)
    # issue 28's idm train/label items against the real owl on a 2-step micro run
    d2e_add_test(NAME idm_cli_reliability_test SOURCES ${CMAKE_CURRENT_LIST_DIR}/cli_reliability_test.cpp
                 LIBS nlohmann_json::nlohmann_json LABELS idm)
    add_dependencies(idm_cli_reliability_test owl)
    # Issue 25's learnability target on the synthetic pan scene (bench/idm/pan_learnability.sh with CHECK=1:
    # data, 4000 training steps, labels of the held-out episodes, Pearson >= 0.95 and keyboard accuracy >= 0.9
    # within 15 min): ~20 min, so slow. One torch thread: on 2 cores a second one slowed the steps (0.29 s against
    # ~0.2 s), the frame decoder needing the other core.
    add_test(NAME idm.pan_learnability
      COMMAND ${CMAKE_COMMAND} -E env CHECK=1 THREADS=1 OWL=$<TARGET_FILE:owl>
              ${CMAKE_SOURCE_DIR}/bench/idm/pan_learnability.sh ${CMAKE_BINARY_DIR}/test-output/pan-learnability
      WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
    set_tests_properties(idm.pan_learnability PROPERTIES LABELS "idm;slow" TIMEOUT 3000)
    # bench/idm/experiment.py --smoke end to end (records 2 short episodes of real games under Xvfb, trains,
    # labels, scores, writes the report; then a cached rerun): a few minutes, so slow.
    find_package(Python3 COMPONENTS Interpreter)
    if(Python3_Interpreter_FOUND)
      add_test(NAME idm.experiment_smoke
        COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_LIST_DIR}/experiment_smoke.py ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR}
        WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
      set_tests_properties(idm.experiment_smoke PROPERTIES LABELS "idm;slow;xvfb" TIMEOUT 1200)
      # bench/idm/recipe_report.py (docs/results/idm-recipe.md) on two toy runs made from the pan scene: ~15 s.
      add_test(NAME idm.recipe_report
        COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_LIST_DIR}/recipe_report_test.py ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR}
        WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
      set_tests_properties(idm.recipe_report PROPERTIES LABELS "idm" TIMEOUT 300)
    endif()
  endif()
endif()
