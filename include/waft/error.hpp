// The one exception type of the engine: its message names the cause (the OpenCL status such as
// CL_OUT_OF_RESOURCES, the file, the key, the flag). Part of the public API.
#pragma once

#include <stdexcept>
#include <string>

#include "waft/export.h"

namespace waft {

class WAFT_API Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what, int cl_code = 0)
      : std::runtime_error(what), cl_code_(cl_code) {}
  // The OpenCL status code behind the error, or 0 when it did not come from OpenCL.
  int cl_code() const { return cl_code_; }

 private:
  int cl_code_;
};

}  // namespace waft
