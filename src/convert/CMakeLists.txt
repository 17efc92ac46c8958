# d2e_convert: public datasets into OWAMcap (OpenAI VPT Minecraft episodes, the CS:GO deathmatch
# HDF5 files); docs/convert.md.
pkg_check_modules(HDF5 REQUIRED IMPORTED_TARGET hdf5)
add_library(d2e_convert
  episode.cpp
  hdf5_file.cpp
  vpt.cpp
  csgo.cpp)
target_include_directories(d2e_convert PUBLIC ${CMAKE_SOURCE_DIR}/src)
# libhdf5 is loaded when the first HDF5 file is opened (hdf5_file.cpp), by the soname of the library
# pkg-config names: headers here, no link.
find_library(D2E_HDF5_LIBRARY NAMES ${HDF5_LIBRARIES} HINTS ${HDF5_LIBRARY_DIRS} NO_DEFAULT_PATH)
find_program(D2E_OBJDUMP objdump REQUIRED)
execute_process(COMMAND ${D2E_OBJDUMP} -p ${D2E_HDF5_LIBRARY} OUTPUT_VARIABLE _hdf5_dyn)
string(REGEX MATCH "SONAME +([^ \n]+)" _m "${_hdf5_dyn}")
if(NOT CMAKE_MATCH_1)
  message(FATAL_ERROR "convert: cannot read the SONAME of ${D2E_HDF5_LIBRARY}")
endif()
target_compile_definitions(d2e_convert PRIVATE D2E_HDF5_SONAME="${CMAKE_MATCH_1}")
target_include_directories(d2e_convert PRIVATE ${HDF5_INCLUDE_DIRS})
target_link_libraries(d2e_convert PUBLIC d2e_owa d2e_media d2e_util PRIVATE fmt::fmt nlohmann_json::nlohmann_json)
