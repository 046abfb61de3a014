# libFuzzer targets for the loaders (clang only):
#   CC=clang CXX=clang++ cmake -S fuzz -B build-fuzz && cmake --build build-fuzz
#   ./build-fuzz/fuzz_unpickle fuzz/corpus/unpickle -max_total_time=60
# (also fuzz_weights, fuzz_yaml, fuzz_image; scripts/test_fuzz.sh runs each for 60 s).
cmake_minimum_required(VERSION 3.18)
project(waft_fuzz LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "the fuzz targets need clang (CXX=clang++)")
endif()
set(ROOT ${CMAKE_CURRENT_SOURCE_DIR}/..)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip)
find_package(nlohmann_json REQUIRED)
find_package(yaml-cpp REQUIRED)
list(APPEND CMAKE_MODULE_PATH "${ROOT}/cmake")  # only these modules (cmake/FindOpenCV.cmake)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
set(SAN -fsanitize=address,undefined -fno-sanitize-recover=undefined -g -O1)
add_library(waft_loaders STATIC ${ROOT}/host/error.cpp ${ROOT}/host/pickle.cpp
                                ${ROOT}/host/weights.cpp ${ROOT}/model/config.cpp)
target_include_directories(waft_loaders PUBLIC ${ROOT} ${ROOT}/include)
target_compile_options(waft_loaders PUBLIC ${SAN} -fsanitize=fuzzer-no-link)
target_link_options(waft_loaders PUBLIC -fsanitize=address,undefined)
target_link_libraries(waft_loaders PUBLIC PkgConfig::LIBZIP nlohmann_json::nlohmann_json yaml-cpp)
# The image input path: OpenCV's decoders (not instrumented: Debian's build) and our conversions.
add_library(waft_images STATIC ${ROOT}/host/image_io.cpp ${ROOT}/host/npy.cpp)
target_link_libraries(waft_images PUBLIC waft_loaders ${OpenCV_LIBS})
foreach(t unpickle weights yaml image)
  add_executable(fuzz_${t} fuzz_${t}.cpp)
  target_link_libraries(fuzz_${t} PRIVATE waft_loaders)
  target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
endforeach()
target_link_libraries(fuzz_image PRIVATE waft_images)
