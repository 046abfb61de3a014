cmake_minimum_required(VERSION 3.18)
project(waft_stereo VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(WAFT_BUILD_TESTS "Build the doctest suite" ON)
option(WAFT_BUILD_BENCH "Build the benchmarks" ON)

# The project targets OpenCL 1.2 devices; the C++ bindings are told so explicitly.
find_package(OpenCL REQUIRED)
find_package(Threads REQUIRED)
# libzip through pkg-config: Debian's CMake package for it also demands the zipcmp tools.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip)
find_package(nlohmann_json REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio)

# --- kernels embedded into the binary -------------------------------------------------------
file(GLOB WAFT_CL_SOURCES CONFIGURE_DEPENDS "${CMAKE_SOURCE_DIR}/kernels/*.cl")
set(WAFT_EMBEDDED "${CMAKE_BINARY_DIR}/generated/embedded_kernels.cpp")
add_custom_command(
  OUTPUT "${WAFT_EMBEDDED}"
  COMMAND ${CMAKE_COMMAND} -DKERNEL_DIR=${CMAKE_SOURCE_DIR}/kernels -DOUTPUT=${WAFT_EMBEDDED}
          -P ${CMAKE_SOURCE_DIR}/cmake/embed_kernels.cmake
  DEPENDS ${WAFT_CL_SOURCES} ${CMAKE_SOURCE_DIR}/cmake/embed_kernels.cmake
  COMMENT "Embedding OpenCL kernels")

# --- the engine library ---------------------------------------------------------------------
file(GLOB WAFT_HOST_SOURCES CONFIGURE_DEPENDS "${CMAKE_SOURCE_DIR}/host/*.cpp"
     "${CMAKE_SOURCE_DIR}/host/ops/*.cpp" "${CMAKE_SOURCE_DIR}/model/*.cpp")
add_library(waft ${WAFT_HOST_SOURCES} ${WAFT_EMBEDDED})
target_include_directories(waft PUBLIC ${CMAKE_SOURCE_DIR})
target_compile_definitions(waft PUBLIC CL_HPP_TARGET_OPENCL_VERSION=120
                                       CL_HPP_MINIMUM_OPENCL_VERSION=120 CL_HPP_ENABLE_EXCEPTIONS
                                       WAFT_SOURCE_KERNELS_DIR="${CMAKE_SOURCE_DIR}/kernels")
target_link_libraries(waft PUBLIC OpenCL::OpenCL Threads::Threads PRIVATE PkgConfig::LIBZIP
                                                                         nlohmann_json::nlohmann_json yaml-cpp ${OpenCV_LIBS})
target_compile_options(waft PRIVATE -Wall -Wextra)

add_executable(waft-stereo tools/waft_stereo.cpp)
target_link_libraries(waft-stereo PRIVATE waft ${OpenCV_LIBS})
target_compile_options(waft-stereo PRIVATE -Wall -Wextra)
add_executable(waft-make-checkpoint tools/make_checkpoint.cpp)
target_link_libraries(waft-make-checkpoint PRIVATE waft)
target_compile_options(waft-make-checkpoint PRIVATE -Wall -Wextra)

# --- benchmarks -----------------------------------------------------------------------------
if(WAFT_BUILD_BENCH)
  add_executable(waft-bench-ops bench/bench_ops.cpp)
  target_link_libraries(waft-bench-ops PRIVATE waft)
  target_compile_options(waft-bench-ops PRIVATE -Wall -Wextra)
  add_executable(waft-bench bench/waft_bench.cpp)
  target_link_libraries(waft-bench PRIVATE waft nlohmann_json::nlohmann_json)
  target_compile_options(waft-bench PRIVATE -Wall -Wextra)
  # OpenBLAS, when present, is the side-by-side reference for GEMM speed.
  find_library(OPENBLAS_LIB NAMES openblas)
  find_path(CBLAS_INCLUDE NAMES cblas.h PATH_SUFFIXES openblas)
  if(OPENBLAS_LIB AND CBLAS_INCLUDE)
    target_compile_definitions(waft-bench-ops PRIVATE WAFT_HAVE_CBLAS=1)
    target_include_directories(waft-bench-ops PRIVATE ${CBLAS_INCLUDE})
    target_link_libraries(waft-bench-ops PRIVATE ${OPENBLAS_LIB})
  endif()
endif()

# --- tests ----------------------------------------------------------------------------------
if(WAFT_BUILD_TESTS)
  if(NOT WAFT_BUILD_BENCH)
    message(FATAL_ERROR "WAFT_BUILD_TESTS needs WAFT_BUILD_BENCH (a test runs waft-bench)")
  endif()
  enable_testing()
  find_package(doctest REQUIRED)
  find_package(Eigen3 REQUIRED NO_MODULE)
  file(GLOB WAFT_TEST_SOURCES CONFIGURE_DEPENDS "${CMAKE_SOURCE_DIR}/tests/*.cpp")
  add_executable(waft-tests ${WAFT_TEST_SOURCES})
  find_package(OpenSSL REQUIRED)  # SHA-256 of the fixture's state dict (the digest it records)
  target_link_libraries(waft-tests PRIVATE waft doctest::doctest Eigen3::Eigen PkgConfig::LIBZIP
                                           OpenSSL::Crypto ${OpenCV_LIBS})
  target_compile_definitions(waft-tests PRIVATE WAFT_TEST_DATA="${CMAKE_SOURCE_DIR}/tests/data"
                                                WAFT_SHARED_DIR="${CMAKE_SOURCE_DIR}/../shared"
                                                WAFT_CLI="$<TARGET_FILE:waft-stereo>"
                                                WAFT_BENCH="$<TARGET_FILE:waft-bench>")
  add_dependencies(waft-tests waft-stereo waft-bench)
  target_compile_options(waft-tests PRIVATE -Wall -Wextra)
  # One CTest entry per test file (doctest's --source-file filter), so failures are located and
  # ctest -j can spread them.
  foreach(src ${WAFT_TEST_SOURCES})
    get_filename_component(tname "${src}" NAME_WE)
    if(tname MATCHES "^test_" AND NOT tname STREQUAL "test_main")
      add_test(NAME ${tname} COMMAND waft-tests "--source-file=*${tname}.cpp")
      set_tests_properties(${tname} PROPERTIES TIMEOUT 900)
    endif()
  endforeach()
endif()
