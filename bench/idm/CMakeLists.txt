if(TARGET d2e_idm_core)
  add_executable(idm_label_bench label_bench.cpp)
  target_link_libraries(idm_label_bench PRIVATE d2e_idm_core)
  # With the libtorch model library the benchmark can also run a real model (--model RUN_DIR).
  if(TARGET d2e_idm)
    target_link_libraries(idm_label_bench PRIVATE d2e_idm)
    target_compile_definitions(idm_label_bench PRIVATE D2E_HAVE_IDM_TORCH=1)
  endif()
endif()
