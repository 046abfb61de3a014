// Layout moves of token sequences (kernels/layout.cl).
#pragma once

#include "host/ops/op_util.hpp"

namespace waft::ops {

// Element strides of a [N, T, C] walk through a tensor (channels contiguous).
struct Strided3d {
  int offset = 0;        // first element
  int batch_stride = 0;  // elements between consecutive n
  int token_stride = 0;  // elements between consecutive t
};

// dst[d.offset + n*d.batch_stride + t*d.token_stride + c] = src[s.offset + ...] for n < N,
// t < T, c < C. Both tensors must hold every element addressed (checked).
void copy3d(Graph& g, const std::string& name, TensorId src, const Strided3d& s, TensorId dst,
            const Strided3d& d, int N, int T, int C);

// [N, 1, 1 + h*w, C] = [cls; patch tokens] + pos, with cls [1,1,1,C], patch [N,h,w,C] and
// pos [1,1,1+h*w,C].
TensorId assemble_tokens(Graph& g, const std::string& name, TensorId cls, TensorId patch,
                         TensorId pos);

}  // namespace waft::ops
