// Transposed 2-D convolution with kernel = stride = k (no overlapping patches; the DPT
// resize layers, k = 8, 4, 2) over channels-last tensors (kernels/conv_transpose.cl):
//   out[n, y*k + a, x*k + b, out_off + o] = act(bias[o] + sum_i x[n, y, x, x_off + i] W[i, o, a,
//   b])
// a GEMM [pixels, cin] x [cin, k*k*cout] with a scattered store. The variant (CPU-style or
// local-memory tiles) comes from the graph's Tuning (`conv`).
#pragma once

#include <vector>

#include "host/ops/op_util.hpp"

namespace waft::ops {

// Columns per sub-pixel (a, b) of the packed weight: cout padded to the widest channel block
// conv2d_vectors may pick for it (as conv2d_ldw), so that no block straddles two sub-pixels.
int conv_transpose_ldt(int cout);

// PyTorch [cin, cout, k, k] -> the matrix [i, j = (a*k + b)*ldt + o] (ldt =
// conv_transpose_ldt(cout), zero-padded), stored in column panels of p = 16*vectors columns
// (vectors: conv2d_vectors): element (i, j) at ((j / p)*cin + i)*p + j % p (one CPU work-item's
// weights are contiguous).
std::vector<float> pack_conv_transpose_weight(const std::vector<float>& w, int cin, int cout, int k,
                                              int vectors);

struct ConvTransposeWeights {
  // [1, panels, cin, 16*vectors]: k*k*conv_transpose_ldt(cout) columns as panels, their width in
  // the shape (as Conv2dWeights::w)
  TensorId w = kNoTensor;
  TensorId bias = kNoTensor;  // [1, 1, 1, conv_transpose_ldt(cout)] or none
  int cin = 0, cout = 0, k = 1;
  int vectors = 1;  // the CPU kernel's channel block (float16 vectors) the panels were packed for
};

// Packs and uploads (as graph constants) a PyTorch-layout weight [cin, cout, k, k] (note: the
// sizes come in the layout's order, cin first) and optional bias (empty: none).
ConvTransposeWeights upload_conv_transpose(Graph& g, const std::string& name,
                                           const std::vector<float>& w,
                                           const std::vector<float>& bias, int cin, int cout,
                                           int k);

// Writes channels [out_offset, out_offset + w.cout) of an existing tensor `out` of size
// [n, h*k, w*k, >= out_offset + w.cout]. x supplies channels [x_offset, x_offset + w.cin).
void conv_transpose_into(Graph& g, const std::string& name, TensorId x, int x_offset,
                         const ConvTransposeWeights& w, TensorId out, int out_offset,
                         Act act = Act::None);

// A new tensor [n, h*k, w*k, w.cout].
TensorId conv_transpose(Graph& g, const std::string& name, TensorId x,
                        const ConvTransposeWeights& w, Act act = Act::None);

}  // namespace waft::ops
