add_executable(sim_bench sim_bench.cpp)
target_link_libraries(sim_bench PRIVATE d2e_sim)
