d2e_add_test(NAME util_same_file_test SOURCES same_file_test.cpp LIBS d2e_util LABELS util)
