# Benchmarks: each prints a table with ratios against a baseline measured in the same run.
foreach(area mcap owa media capture data idm sim)
  if(EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/${area}/CMakeLists.txt")
    add_subdirectory(${area})
  endif()
endforeach()
