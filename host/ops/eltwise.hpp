// Stand-alone element-wise ops (kernels/eltwise.cl).
#pragma once

#include "host/ops/op_util.hpp"

namespace waft::ops {

// y = act(x * scale + shift). Returns the new tensor (same shape as x).
TensorId unary(Graph& g, const std::string& name, TensorId x, Act act, float scale = 1.f,
               float shift = 0.f);
inline TensorId gelu(Graph& g, const std::string& name, TensorId x) {
  return unary(g, name, x, Act::Gelu);
}
inline TensorId silu(Graph& g, const std::string& name, TensorId x) {
  return unary(g, name, x, Act::Silu);
}
// y = a + b (same shapes).
TensorId add(Graph& g, const std::string& name, TensorId a, TensorId b);

}  // namespace waft::ops
