# The native half of the Python package waft_stereo (pip install . at the repository root; see
# pyproject.toml). The module links the shared library on its public API only, as the
# command-line program does, and both are installed side by side in the package folder: the
# module finds the library through RPATH $ORIGIN, and the kernels are embedded in the library, so
# nothing outside the installed package is read at run time.
find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
if(NOT nanobind_ROOT)
  execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
                  OUTPUT_VARIABLE nanobind_ROOT OUTPUT_STRIP_TRAILING_WHITESPACE
                  RESULT_VARIABLE _waft_nb)
  if(NOT _waft_nb EQUAL 0)
    message(FATAL_ERROR "WAFT_PYTHON needs nanobind in ${Python_EXECUTABLE} (pip install nanobind)")
  endif()
endif()
find_package(nanobind CONFIG REQUIRED)

nanobind_add_module(_waft_stereo NB_STATIC src/module.cpp)
target_link_libraries(_waft_stereo PRIVATE waftstereo)
target_compile_options(_waft_stereo PRIVATE -Wall -Wextra)
set_target_properties(_waft_stereo PROPERTIES INSTALL_RPATH "$ORIGIN")

install(TARGETS _waft_stereo LIBRARY DESTINATION waft_stereo COMPONENT python)
# The library under its soname only (libwaftstereo.so.0, what the module's DT_NEEDED names): a
# wheel cannot hold symbolic links, so the versioned file and its links would be three copies.
get_target_property(_waft_soversion waftstereo SOVERSION)
install(FILES "$<TARGET_FILE:waftstereo>" DESTINATION waft_stereo COMPONENT python
        RENAME "${CMAKE_SHARED_LIBRARY_PREFIX}waftstereo${CMAKE_SHARED_LIBRARY_SUFFIX}.${_waft_soversion}")
