cmake_minimum_required(VERSION 3.18)
project(waft_stereo VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# ccache, when installed (scripts/setup.sh installs it), for every compile of this project: the
# test command compiles the engine's objects twice with the same flags (build/ and the Python
# wheel's build-py/), and a rebuild after switching branches recompiles nothing it has seen.
option(WAFT_CCACHE "Compile through ccache when it is installed" ON)
if(WAFT_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  find_program(WAFT_CCACHE_PROGRAM ccache)
  if(WAFT_CCACHE_PROGRAM)
    set(CMAKE_CXX_COMPILER_LAUNCHER "${WAFT_CCACHE_PROGRAM}")
  endif()
endif()

option(WAFT_BUILD_TESTS "Build the doctest suite" ON)
option(WAFT_BUILD_BENCH "Build the benchmarks" ON)
# The Python module waft_stereo (python/): on under scikit-build-core (pip install .), which sets
# SKBUILD; needs nanobind (PyPI) in the Python that builds it.
if(DEFINED SKBUILD)
  set(WAFT_PYTHON_DEFAULT ON)
else()
  set(WAFT_PYTHON_DEFAULT OFF)
endif()
option(WAFT_PYTHON "Build the Python module waft_stereo" ${WAFT_PYTHON_DEFAULT})

# The project targets OpenCL 1.2 devices; the C++ bindings are told so explicitly.
find_package(OpenCL REQUIRED)
find_package(Threads REQUIRED)
# libzip through pkg-config: Debian's CMake package for it also demands the zipcmp tools.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip)
find_package(nlohmann_json REQUIRED)
find_package(yaml-cpp REQUIRED)
# Eigen (header-only): load-time weight compositions in double (host/ops/upconv.cpp).
find_package(Eigen3 REQUIRED NO_MODULE)
# cmake/FindOpenCV.cmake: only these four modules, from their own Debian -dev packages (the
# CMake package of Debian's OpenCV comes only with libopencv-dev, which pulls every module).
list(APPEND CMAKE_MODULE_PATH "${CMAKE_SOURCE_DIR}/cmake")
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio)
include(GNUInstallDirs)

# --- kernels embedded into the binary -------------------------------------------------------
file(GLOB WAFT_CL_SOURCES CONFIGURE_DEPENDS "${CMAKE_SOURCE_DIR}/kernels/*.cl"
     "${CMAKE_SOURCE_DIR}/kernels/tuning/*.json")
set(WAFT_EMBEDDED "${CMAKE_BINARY_DIR}/generated/embedded_kernels.cpp")
add_custom_command(
  OUTPUT "${WAFT_EMBEDDED}"
  COMMAND ${CMAKE_COMMAND} -DKERNEL_DIR=${CMAKE_SOURCE_DIR}/kernels -DOUTPUT=${WAFT_EMBEDDED}
          -P ${CMAKE_SOURCE_DIR}/cmake/embed_kernels.cmake
  DEPENDS ${WAFT_CL_SOURCES} ${CMAKE_SOURCE_DIR}/cmake/embed_kernels.cmake
  COMMENT "Embedding OpenCL kernels and tuning tables")

# --- the engine library ---------------------------------------------------------------------
# One set of objects, two libraries: `waft` (static, every internal header; tests and benchmarks)
# and `waftstereo` (shared, exports only the public API of include/waft, which carries
# WAFT_API; everything else is hidden).
file(GLOB WAFT_HOST_SOURCES CONFIGURE_DEPENDS "${CMAKE_SOURCE_DIR}/host/*.cpp"
     "${CMAKE_SOURCE_DIR}/host/ops/*.cpp" "${CMAKE_SOURCE_DIR}/model/*.cpp")
add_library(waft_objects OBJECT ${WAFT_HOST_SOURCES} ${WAFT_EMBEDDED})
set_target_properties(waft_objects PROPERTIES POSITION_INDEPENDENT_CODE ON
                                              CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
target_include_directories(waft_objects PUBLIC ${CMAKE_SOURCE_DIR} ${CMAKE_SOURCE_DIR}/include)
target_compile_definitions(waft_objects PUBLIC CL_HPP_TARGET_OPENCL_VERSION=120
                                               CL_HPP_MINIMUM_OPENCL_VERSION=120 CL_HPP_ENABLE_EXCEPTIONS
                                               WAFT_SOURCE_KERNELS_DIR="${CMAKE_SOURCE_DIR}/kernels")
target_link_libraries(waft_objects PUBLIC OpenCL::OpenCL Threads::Threads PkgConfig::LIBZIP
                                          nlohmann_json::nlohmann_json yaml-cpp ${OpenCV_LIBS})
# Private and header-only: nothing of Eigen reaches the installed package's users.
target_link_libraries(waft_objects PRIVATE Eigen3::Eigen)
target_compile_options(waft_objects PRIVATE -Wall -Wextra)

add_library(waft STATIC)
target_link_libraries(waft PUBLIC waft_objects)

add_library(waftstereo SHARED)
add_library(WaftStereo::waftstereo ALIAS waftstereo)
target_link_libraries(waftstereo PRIVATE waft_objects)
target_include_directories(waftstereo PUBLIC $<BUILD_INTERFACE:${CMAKE_SOURCE_DIR}/include>
                                             $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
set_target_properties(waftstereo PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION 0
                                            EXPORT_NAME waftstereo)

# The command-line program sees only the public headers (include/), as any embedding product.
add_executable(waft-stereo tools/waft_stereo.cpp)
target_link_libraries(waft-stereo PRIVATE waftstereo nlohmann_json::nlohmann_json
                                          opencv_core opencv_imgproc opencv_videoio)
target_compile_options(waft-stereo PRIVATE -Wall -Wextra)
set_target_properties(waft-stereo PROPERTIES INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}")
add_executable(waft-make-checkpoint tools/make_checkpoint.cpp)
target_link_libraries(waft-make-checkpoint PRIVATE waft)
target_compile_options(waft-make-checkpoint PRIVATE -Wall -Wextra)

# --- installation: library, headers, programs, CMake package, pkg-config file -------------------
include(CMakePackageConfigHelpers)
install(TARGETS waftstereo EXPORT WaftStereoTargets
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(TARGETS waft-stereo RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(FILES include/waft/stereo.h include/waft/stereo.hpp include/waft/error.hpp
              include/waft/export.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/waft)
set(WAFT_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/WaftStereo)
install(EXPORT WaftStereoTargets NAMESPACE WaftStereo:: DESTINATION ${WAFT_CMAKE_DIR})
configure_package_config_file(cmake/WaftStereoConfig.cmake.in
                              ${CMAKE_BINARY_DIR}/WaftStereoConfig.cmake
                              INSTALL_DESTINATION ${WAFT_CMAKE_DIR})
write_basic_package_version_file(${CMAKE_BINARY_DIR}/WaftStereoConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_BINARY_DIR}/WaftStereoConfig.cmake
              ${CMAKE_BINARY_DIR}/WaftStereoConfigVersion.cmake DESTINATION ${WAFT_CMAKE_DIR})
# Relocatable: the prefix is found from the .pc file's own folder (cmake --install --prefix).
file(RELATIVE_PATH WAFT_PC_UP "/p/${CMAKE_INSTALL_LIBDIR}/pkgconfig" "/p")
configure_file(cmake/waftstereo.pc.in ${CMAKE_BINARY_DIR}/waftstereo.pc @ONLY)
install(FILES ${CMAKE_BINARY_DIR}/waftstereo.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)

# --- the Python module (python/, pip install .) ------------------------------------------------
if(WAFT_PYTHON)
  add_subdirectory(python)
endif()

# --- benchmarks -----------------------------------------------------------------------------
if(WAFT_BUILD_BENCH)
  add_executable(waft-bench-ops bench/bench_ops.cpp)
  target_link_libraries(waft-bench-ops PRIVATE waft)
  target_compile_options(waft-bench-ops PRIVATE -Wall -Wextra)
  add_executable(waft-bench-precision bench/precision_check.cpp)
  target_link_libraries(waft-bench-precision PRIVATE waft nlohmann_json::nlohmann_json ${OpenCV_LIBS})
  target_compile_options(waft-bench-precision PRIVATE -Wall -Wextra)
  add_executable(waft-bench bench/waft_bench.cpp bench/plot.cpp)
  target_link_libraries(waft-bench PRIVATE waft nlohmann_json::nlohmann_json)
  target_compile_options(waft-bench PRIVATE -Wall -Wextra)
  # OpenBLAS, when present, is the side-by-side reference for GEMM speed.
  find_library(OPENBLAS_LIB NAMES openblas)
  find_path(CBLAS_INCLUDE NAMES cblas.h PATH_SUFFIXES openblas)
  install(TARGETS waft-bench RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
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
  file(GLOB WAFT_TEST_SOURCES CONFIGURE_DEPENDS "${CMAKE_SOURCE_DIR}/tests/*.cpp")
  # bench/plot.cpp: the plot's line fit is tested (tests/test_peak.cpp).
  add_executable(waft-tests ${WAFT_TEST_SOURCES} ${CMAKE_SOURCE_DIR}/bench/plot.cpp)
  find_package(OpenSSL REQUIRED)  # SHA-256 of the fixture's state dict (the digest it records)
  target_link_libraries(waft-tests PRIVATE waft doctest::doctest Eigen3::Eigen PkgConfig::LIBZIP
                                           OpenSSL::Crypto ${OpenCV_LIBS})
  target_compile_definitions(waft-tests PRIVATE WAFT_TEST_DATA="${CMAKE_SOURCE_DIR}/tests/data"
                                                WAFT_SHARED_DIR="${CMAKE_SOURCE_DIR}/../shared"
                                                WAFT_CLI="$<TARGET_FILE:waft-stereo>"
                                                WAFT_BENCH="$<TARGET_FILE:waft-bench>"
                                                WAFT_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
                                                WAFT_BINARY_DIR="${CMAKE_BINARY_DIR}")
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
  # Install into a temporary prefix and build examples/ out of tree against the package.
  add_test(NAME test_install COMMAND bash ${CMAKE_SOURCE_DIR}/tests/install_consumer.sh
                                     ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR})
  set_tests_properties(test_install PROPERTIES TIMEOUT 900)
endif()
