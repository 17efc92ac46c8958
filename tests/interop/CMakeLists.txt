# Interoperability with @mcap/core, the TypeScript reference implementation
# (npm packages in tests/interop/node_modules, installed by scripts/setup.sh).
# The tests fail (they do not skip) when node or the npm packages are missing.
add_executable(mcap_interop_tool mcap_interop_tool.cpp)
target_link_libraries(mcap_interop_tool PRIVATE d2e_mcap nlohmann_json::nlohmann_json)

find_program(D2E_NODE node)
if(NOT D2E_NODE)
  set(D2E_NODE node)  # the tests then fail with "could not find executable"
endif()
foreach(direction d2e_to_ts ts_to_d2e)
  add_test(NAME interop.mcap_${direction}
    COMMAND ${D2E_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/${direction}.mjs
            $<TARGET_FILE:mcap_interop_tool> ${CMAKE_CURRENT_BINARY_DIR}/${direction})
  set_tests_properties(interop.mcap_${direction} PROPERTIES LABELS interop TIMEOUT 120)
endforeach()
