d2e_add_test(NAME util_same_file_test SOURCES same_file_test.cpp LIBS d2e_util LABELS util)
d2e_add_test(NAME util_error_test SOURCES error_test.cpp LIBS d2e_util)
d2e_add_test(NAME util_shared_library_test SOURCES shared_library_test.cpp LIBS d2e_util LABELS util)
d2e_add_test(NAME util_json_integer_test SOURCES json_integer_test.cpp LIBS d2e_util nlohmann_json::nlohmann_json
             LABELS util)
