# d2e_sim: MuJoCo tasks, OSMesa rendering, scripted experts, demos and evaluation (no libtorch).
# Debian's libmujoco-dev (2.2.2): headers in /usr/include/mujoco. Its CMake config names a qhull
# include folder that is not installed, so find the header and library directly.
find_path(MUJOCO_INCLUDE_DIR mujoco/mujoco.h REQUIRED)
find_library(MUJOCO_LIBRARY mujoco REQUIRED)
pkg_check_modules(OSMESA REQUIRED IMPORTED_TARGET osmesa)
find_package(PNG REQUIRED)

add_library(d2e_sim env.cpp manipulation.cpp navigation.cpp render.cpp policy.cpp demos.cpp)
target_include_directories(d2e_sim PUBLIC ${CMAKE_SOURCE_DIR}/src ${MUJOCO_INCLUDE_DIR})
target_compile_definitions(d2e_sim PRIVATE D2E_SIM_SCENE_DIR="${CMAKE_SOURCE_DIR}/sim/scenes")
target_link_libraries(d2e_sim PUBLIC d2e_util ${MUJOCO_LIBRARY} fmt::fmt PRIVATE d2e_media PkgConfig::OSMESA PNG::PNG nlohmann_json::nlohmann_json)
