// Square-kernel 2-D convolution (kernels/conv2d.cl) over channels-last tensors, as an implicit
// GEMM with a fused epilogue:
//   out[n, oy, ox, out_off + o] = residual[n, oy, ox, res_off + o]
//                                 + act(bias[o] + sum_{ky,kx,ci} x[n, oy*s-p+ky, ox*s-p+kx,
//                                 x_off+ci]
//                                                                 * W[o, ci, ky, kx])
// with zero padding p, stride s, output size (in + 2p - k)/s + 1. The variant (CPU-style or
// local-memory tiles) comes from the graph's Tuning (`conv`).
#pragma once

#include <string>
#include <vector>

#include "host/ops/op_util.hpp"

namespace waft::ops {

// float16 vectors of output channels per work-item in the CPU kernels (1 to 3). With 32 vector
// registers (AVX-512: native float width 16), chosen from the channel count so that little of
// the last block is padding (48 channels: 3 vectors, one block; 96 and 192: 2). With 16 (AVX2,
// where a float16 is two of them) one vector, as the GEMM's and Winograd's 6 x 16 micro-tiles:
// 2 vectors x 4 pixels filled all 16 registers with accumulators and used each weight for 4
// products, not 6 (DAv2S-4's direct convolutions at 272x480 went from 55-59 % of the FMA peak
// to 89-100 %, the transposed ones from 39-45 % to 59-64 %, Zen 3, bench/RESULTS.md).
int conv2d_vectors(const Tuning& t, int cout);
// The CPU-style kernels' rule of conv2d_vectors, for a native float width (Winograd's, whatever
// style the direct convolutions take).
int cpu_conv_vectors(int native_float_width, int cout);
// Output pixels per work-item of the CPU kernels (conv2d_cpu, conv_transpose_cpu) for a block of
// `vectors` float16s: Tuning::conv_cpu_pixels when forced, with WAFT_TUNE=off or for GPU-style
// kernels, else the device's stored choice, else measured now (a 3x3 stride-2 convolution,
// each of Tuning::conv_cpu_pixel_candidates) and stored.
int conv_cpu_pixels_choice(Graph& g, int vectors);
// Work-items per group of the CPU kernels, along the pixel blocks (shared with conv_transpose).
// One fixed size: PoCL compiles a work-group function per local size, and idle work-items at
// the end of a row return at once.
constexpr size_t kConvCpuGroup = 8;
// Columns of the packed weight: cout rounded up to the widest channel block conv2d_vectors may
// pick for it (a multiple of every block it may pick, so the width depends on cout alone).
int conv2d_ldw(int cout);
// Stride-1 3x3 convolutions of cin -> cout channels direct (0) or through Winograd F(m x m, 3x3)
// (m = 2, 4, 6) on this graph's device: Tuning::conv_winograd when set (>= 0: tests,
// WAFT_WINOGRAD), else the device's stored choice for the convolution's shape class, else
// (WAFT_TUNE not off, CPU-style kernels) measured now for that class and stored, else 0.
int conv3x3_winograd_choice(Graph& g, int cin, int cout);
// The tuning key ("3x3 s1 c=48", "3x3 s1 c=384") of the shape class whose choice a cin -> cout
// convolution takes (conv2d.cpp: the nearer class in log(cin x cout)).
std::string conv3x3_winograd_key(int cin, int cout);
// Output size of one spatial dimension; throws when the kernel does not fit.
int conv2d_out_size(int in, int k, int stride, int pad);

// PyTorch [cout, cin, k, k] -> the matrix [r = (ky*k + kx)*cin + ci, o] with conv2d_ldw(cout)
// zero-padded columns, stored in column panels of b = 16*vectors columns (vectors:
// conv2d_vectors): element (r, o) at ((o / b)*k*k*cin + r)*b + o % b (one CPU work-item's
// weights are contiguous).
std::vector<float> pack_conv2d_weight(const std::vector<float>& w, int cout, int cin, int k,
                                      int vectors);
// A per-output-channel vector (bias) zero-padded to conv2d_ldw(cout).
std::vector<float> pack_conv2d_channel_vector(const std::vector<float>& v, int cout);

struct Conv2dWeights {
  // [1, panels, k*k*cin, 16*vectors]: the panels above, their width in the shape (constants are
  // shared between graphs by name and shape: two blockings must not meet under one key)
  TensorId w = kNoTensor;
  TensorId bias = kNoTensor;   // [1, 1, 1, conv2d_ldw(cout)] or none
  TensorId zeros = kNoTensor;  // [1, 1, 1, cin] zeros, read by taps outside the image
  // 3x3 only, when Tuning::conv_winograd asks: U = G w G^T for kernels/winograd.cl (host/ops/
  // winograd.hpp); conv2d_into then takes stride-1 pad-1 convolutions through it.
  TensorId winograd = kNoTensor;
  int cout = 0, cin = 0, k = 1;
  int vectors = 1;  // the CPU kernel's channel block (float16 vectors) the panels were packed for
};

// Packs and uploads (as graph constants) a PyTorch-layout weight [cout, cin, k, k] and optional
// bias (empty: none). stride and pad, when the caller knows them (0 / -1: unknown), let a 3x3
// convolution taken through Winograd skip the direct kernel's copy of the weights.
Conv2dWeights upload_conv2d(Graph& g, const std::string& name, const std::vector<float>& w,
                            const std::vector<float>& bias, int cout, int cin, int k,
                            int stride = 0, int pad = -1);

struct ConvEpilogue {
  Act act = Act::None;            // after the bias, before the residual
  TensorId residual = kNoTensor;  // same n, h, w as the output; added last; may be `out`
  int residual_offset = 0;        // its channels [residual_offset, residual_offset + cout)
};

// Writes channels [out_offset, out_offset + w.cout) of an existing tensor `out` of size
// [n, conv2d_out_size(h), conv2d_out_size(w), >= out_offset + w.cout] (so a channel
// concatenation needs no copy). x supplies channels [x_offset, x_offset + w.cin).
void conv2d_into(Graph& g, const std::string& name, TensorId x, int x_offset,
                 const Conv2dWeights& w, int stride, int pad, TensorId out, int out_offset,
                 const ConvEpilogue& e = {});

// A new tensor [n, ho, wo, w.cout] = conv2d(x).
TensorId conv2d(Graph& g, const std::string& name, TensorId x, const Conv2dWeights& w, int stride,
                int pad, const ConvEpilogue& e = {});

}  // namespace waft::ops
