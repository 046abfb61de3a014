// Tensors of the host graph. Every activation is stored channels-last, [N, H, W, C], so a token
// sequence [N, T, C] is the same memory as a feature map with H*W = T, a 1x1 convolution is a
// GEMM over [N*H*W, C], and a channel concatenation is a write at a channel offset.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

namespace waft {

using TensorId = int;
constexpr TensorId kNoTensor = -1;

// Element type of a tensor in device memory. F16 is half storage (--precision f16): kernels read
// and write it with vload_half/vstore_half and compute in float, so any OpenCL 1.2 device has it.
enum class DType { F32, F16 };

inline size_t dtype_bytes(DType t) {
  return t == DType::F16 ? 2 : 4;
}
inline const char* dtype_name(DType t) {
  return t == DType::F16 ? "f16" : "f32";
}

struct Shape {
  int n = 1, h = 1, w = 1, c = 1;
  size_t numel() const {
    return static_cast<size_t>(n) * static_cast<size_t>(h) * static_cast<size_t>(w) *
           static_cast<size_t>(c);
  }
  size_t pixels() const { return static_cast<size_t>(n) * h * w; }  // rows of the [*, C] matrix
  bool operator==(const Shape& o) const { return n == o.n && h == o.h && w == o.w && c == o.c; }
  bool operator!=(const Shape& o) const { return !(*this == o); }
  std::string str() const {
    return "[" + std::to_string(n) + "," + std::to_string(h) + "," + std::to_string(w) + "," +
           std::to_string(c) + "]";
  }
};

}  // namespace waft
