// Convex x2 upsampling fused with its softmax (kernels/convex_upsample.cl):
//   out[n, 2y+a, 2x+b, c] = multiplier * sum_k softmax_k(mask_scale * mask[n, y, x, 4k + 2a + b])
//                                      * x_pad[n, y + ky - 1, x + kx - 1, c]
// with k = 3 ky + kx over the 3x3 neighbourhood and zero padding whose zeros keep their
// softmax weight. In the network mask_scale = 0.25 (the mask heads' raw output is passed) and
// multiplier = 2 for the disparity (ConvexUp(2d, mask)), 1 for the logits and info.
// The variant follows Tuning::conv (CPU: a work-item per low-resolution pixel, vectorised over
// channels; Tiled/GPU: a work-item per output element).
#pragma once

#include "host/ops/channels.hpp"
#include "host/ops/op_util.hpp"

namespace waft::ops {

struct ConvexUpsample {
  float mask_scale = 0.25f;
  float multiplier = 1.f;
};

// A new tensor [N, 2H, 2W, C] from x [N, H, W, C] and mask [N, H, W, 36].
TensorId convex_upsample(Graph& g, const std::string& name, TensorId x, TensorId mask,
                         ConvexUpsample p = {});

// General form: channels `xr` of x, the 36 mask channels from channel mask_offset of `mask`
// (a fused head may hold several outputs), written into channels [out_channel_offset,
// out_channel_offset + count) of `out` [N, 2H, 2W, >= count].
void convex_upsample_into(Graph& g, const std::string& name, TensorId x, ChannelRange xr,
                          TensorId mask, int mask_offset, TensorId out, int out_channel_offset,
                          ConvexUpsample p = {});

// One input of convex_upsample_shared: channels `xr` of x, times `multiplier`, into channels
// [out_offset, out_offset + count) of out [N, 2H, 2W, >= count].
struct ConvexTarget {
  TensorId x = kNoTensor;
  ChannelRange xr;
  TensorId out = kNoTensor;
  int out_offset = 0;
  float multiplier = 1.f;
};

// One or two inputs upsampled with the same mask (the iterations' disparity and info): on CPU
// devices one launch computes the mask's softmaxes once for both (kernels/convex_upsample.cl,
// PAIR); the per-element GPU kernel takes one launch per target ("<name>.<i>"). Each output as
// convex_upsample_into's with that target's multiplier and the shared mask_scale.
void convex_upsample_shared(Graph& g, const std::string& name, TensorId mask, int mask_offset,
                            float mask_scale, const std::vector<ConvexTarget>& targets);

}  // namespace waft::ops
