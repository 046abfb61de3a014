// Errors of the engine: every failure is a waft::Error whose message names the cause (the OpenCL
// error name, the file, the flag). The C boundary, if any, maps them to codes.
#pragma once

#include <string>

#include "waft/error.hpp"

namespace waft {

// "CL_OUT_OF_RESOURCES" for -5, "CL_UNKNOWN_ERROR(-1234)" for codes outside the 1.2/3.0 list.
std::string cl_error_name(int code);

// Throws waft::Error("<what>: <CL name>") when code is not CL_SUCCESS.
void check_cl(int code, const std::string& what);

}  // namespace waft
