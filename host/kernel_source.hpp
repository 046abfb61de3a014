// OpenCL C sources of the kernel families. They are embedded into the binary at build time
// (cmake/embed_kernels.cmake); WAFT_KERNELS_DIR=<folder> loads <folder>/<family>.cl from disk
// instead, so kernels can be edited without rebuilding while developing.
#pragma once

#include <string>
#include <vector>

namespace waft {

struct EmbeddedKernel {
  const char* family;  // file name without .cl
  const char* source;
};

// Generated table of every kernels/*.cl file.
const std::vector<EmbeddedKernel>& embedded_kernels();

// The source of one family ("gemm" for kernels/gemm.cl), with kernels/common.cl prepended
// (shared helpers). Throws waft::Error naming the family or file when it cannot be found.
std::string kernel_source(const std::string& family);

}  // namespace waft
