// The one place that includes the Khronos C++ bindings, with the settings the project uses
// (OpenCL 1.2 API surface, exceptions on). Library code wraps OpenCL calls in cl_try so that every
// failure leaves as a waft::Error that names the call and the OpenCL status.
#pragma once

#ifndef CL_HPP_TARGET_OPENCL_VERSION
#define CL_HPP_TARGET_OPENCL_VERSION 120
#endif
#ifndef CL_HPP_MINIMUM_OPENCL_VERSION
#define CL_HPP_MINIMUM_OPENCL_VERSION 120
#endif
#ifndef CL_HPP_ENABLE_EXCEPTIONS
#define CL_HPP_ENABLE_EXCEPTIONS
#endif
#include <CL/opencl.hpp>
#include <string>
#include <utility>

#include "host/error.hpp"

namespace waft {

template <class F>
auto cl_try(const std::string& what, F&& f) -> decltype(f()) {
  try {
    return f();
  } catch (const cl::Error& e) {
    throw Error(what + ": " + e.what() + " returned " + cl_error_name(e.err()), e.err());
  }
}

}  // namespace waft
