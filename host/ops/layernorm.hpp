// LayerNorm over channels (kernels/layernorm.cl): every pixel (token) of a channels-last tensor
// is normalised over its C values, then scaled and shifted per channel (elementwise affine).
#pragma once

#include <vector>

#include "host/ops/op_util.hpp"

namespace waft::ops {

struct LayerNormWeights {
  TensorId weight = kNoTensor;  // [1, 1, 1, c]
  TensorId bias = kNoTensor;    // [1, 1, 1, c]
  int c = 0;
};

// Uploads PyTorch's weight and bias (both [c], no repacking needed) as graph constants.
LayerNormWeights upload_layer_norm(Graph& g, const std::string& name,
                                   const std::vector<float>& weight,
                                   const std::vector<float>& bias);

// A new tensor, same shape as x, normalised over x's channels (x.c must equal w.c).
// The network uses eps = 1e-6.
TensorId layer_norm(Graph& g, const std::string& name, TensorId x, const LayerNormWeights& w,
                    float eps);

}  // namespace waft::ops
