# Test helpers shared by every area's tests.
add_library(d2e_testing INTERFACE)
target_compile_definitions(d2e_testing INTERFACE
  D2E_SHARED_DIR="${D2E_SHARED_DIR}"
  D2E_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  D2E_BINARY_DIR="${CMAKE_BINARY_DIR}")
target_include_directories(d2e_testing INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(d2e_testing INTERFACE GTest::gtest GTest::gtest_main)

# d2e_add_test(NAME area_name SOURCES ... LIBS ... [LABELS ...])
function(d2e_add_test)
  cmake_parse_arguments(T "" "NAME" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${T_NAME} ${T_SOURCES})
  target_link_libraries(${T_NAME} PRIVATE d2e_testing ${T_LIBS})
  gtest_discover_tests(${T_NAME}
    WORKING_DIRECTORY ${CMAKE_SOURCE_DIR}
    DISCOVERY_TIMEOUT 60
    PROPERTIES LABELS "${T_LABELS}")
endfunction()

foreach(area util mcap mcap_tools owa media capture data idm sim policy corpus interop apps)
  if(EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/${area}/CMakeLists.txt")
    add_subdirectory(${area})
  endif()
endforeach()
