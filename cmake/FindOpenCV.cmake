# find_package(OpenCV REQUIRED COMPONENTS core imgproc ...): only the OpenCV modules asked for,
# from their own headers and shared libraries, as Debian's split packages install them
# (libopencv-core-dev, libopencv-imgproc-dev, libopencv-imgcodecs-dev, libopencv-videoio-dev).
# Debian ships OpenCVConfig.cmake only in libopencv-dev, the metapackage that pulls every module
# (contrib, dnn, viz and with them Qt, VTK, GDAL: about 220 packages); with this module a machine,
# a container image or a wheel build needs the four components the engine links and no more.
#
# Gives the imported targets opencv_<component> (the names OpenCVConfig.cmake uses, so
# target_link_libraries(... opencv_core) reads the same), OpenCV_LIBS (those targets),
# OpenCV_INCLUDE_DIRS and OpenCV_VERSION.
include(FindPackageHandleStandardArgs)

find_path(OpenCV_INCLUDE_DIR opencv2/core.hpp PATH_SUFFIXES opencv4)
if(OpenCV_INCLUDE_DIR AND EXISTS "${OpenCV_INCLUDE_DIR}/opencv2/core/version.hpp")
  file(STRINGS "${OpenCV_INCLUDE_DIR}/opencv2/core/version.hpp" _waft_cv_ver
       REGEX "^#define CV_VERSION_(MAJOR|MINOR|REVISION) +[0-9]+")
  foreach(_part MAJOR MINOR REVISION)
    string(REGEX REPLACE ".*CV_VERSION_${_part} +([0-9]+).*" "\\1" OpenCV_VERSION_${_part}
                         "${_waft_cv_ver}")
  endforeach()
  set(OpenCV_VERSION "${OpenCV_VERSION_MAJOR}.${OpenCV_VERSION_MINOR}.${OpenCV_VERSION_REVISION}")
endif()

set(OpenCV_INCLUDE_DIRS ${OpenCV_INCLUDE_DIR})

set(OpenCV_LIBS "")
foreach(_c ${OpenCV_FIND_COMPONENTS})
  find_library(OpenCV_${_c}_LIBRARY NAMES opencv_${_c})
  find_path(OpenCV_${_c}_INCLUDE_DIR opencv2/${_c}.hpp PATH_SUFFIXES opencv4)
  if(OpenCV_${_c}_LIBRARY AND OpenCV_${_c}_INCLUDE_DIR)
    set(OpenCV_${_c}_FOUND TRUE)
    if(NOT TARGET opencv_${_c})
      add_library(opencv_${_c} UNKNOWN IMPORTED)
      set_target_properties(opencv_${_c} PROPERTIES IMPORTED_LOCATION "${OpenCV_${_c}_LIBRARY}"
                                                    INTERFACE_INCLUDE_DIRECTORIES "${OpenCV_INCLUDE_DIRS}")
    endif()
    list(APPEND OpenCV_LIBS opencv_${_c})
  else()
    set(OpenCV_${_c}_FOUND FALSE)
  endif()
  mark_as_advanced(OpenCV_${_c}_LIBRARY OpenCV_${_c}_INCLUDE_DIR)
endforeach()
mark_as_advanced(OpenCV_INCLUDE_DIR)

find_package_handle_standard_args(
  OpenCV REQUIRED_VARS OpenCV_INCLUDE_DIR VERSION_VAR OpenCV_VERSION
  HANDLE_COMPONENTS)
