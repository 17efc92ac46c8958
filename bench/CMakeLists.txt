# Benchmarks: each prints a table with ratios against a baseline measured in the same run.
include_directories(${CMAKE_CURRENT_SOURCE_DIR})  # bench_clock.hpp
foreach(area mcap owa media capture data idm sim policy)
  if(EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/${area}/CMakeLists.txt")
    add_subdirectory(${area})
  endif()
endforeach()
