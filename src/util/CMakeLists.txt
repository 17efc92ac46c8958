add_library(d2e_util progress.cpp json_text.cpp same_file.cpp error.cpp allocator.cpp shared_library.cpp)
target_include_directories(d2e_util PUBLIC ${CMAKE_SOURCE_DIR}/src)
target_link_libraries(d2e_util PUBLIC ${CMAKE_DL_LIBS})
