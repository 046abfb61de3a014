# Two programs that embed waft-stereo through its installed package:
#   cmake -S examples -B build-examples -DCMAKE_PREFIX_PATH=/where/waft-stereo/is/installed
#   cmake --build build-examples
#   ./build-examples/stereo_c   MODEL CONFIG LEFT RIGHT OUT.pfm
#   ./build-examples/stereo_cpp MODEL CONFIG LEFT RIGHT OUT.pfm
cmake_minimum_required(VERSION 3.18)
project(waft_stereo_examples LANGUAGES C CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(WaftStereo 0.1 REQUIRED)

add_executable(stereo_c stereo_c.c)
target_link_libraries(stereo_c PRIVATE WaftStereo::waftstereo)
add_executable(stereo_cpp stereo_cpp.cpp)
target_link_libraries(stereo_cpp PRIVATE WaftStereo::waftstereo)
if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(stereo_c PRIVATE -Wall -Wextra)
  target_compile_options(stereo_cpp PRIVATE -Wall -Wextra)
endif()
