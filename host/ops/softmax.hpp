// Per-pixel softmax over a channel range and its reductions (kernels/softmax.cl), all
// max-subtracted. One variant for every device (short per-pixel reductions).
#pragma once

#include "host/ops/channels.hpp"
#include "host/ops/op_util.hpp"

namespace waft::ops {

// A new tensor [N, H, W, count]: the softmax over channels `r` of x.
TensorId softmax_channels(Graph& g, const std::string& name, TensorId x, ChannelRange r = {});
// Into channels [out_channel_offset, out_channel_offset + count) of `out` (same pixels as x).
// out may be x itself (in place) when the two ranges coincide.
void softmax_channels_into(Graph& g, const std::string& name, TensorId x, ChannelRange r,
                           TensorId out, int out_channel_offset);

// A new tensor [N, H, W, 1]: channel `pick` (counted inside r) of the softmax over channels r.
// The uncertainty output is softmax_pick(info, {0, 2}, 0).
TensorId softmax_pick(Graph& g, const std::string& name, TensorId x, ChannelRange r, int pick);

// The bin spacing of the soft-argmax: max_value / (bins - 1) (max_value = MAX_DISP/2 at half
// resolution, MAX_DISP at full resolution).
float soft_argmax_step(double max_value, int bins);

// A new tensor [N, H, W, 1]: sum_j softmax(x[r])_j * j * step.
TensorId soft_argmax(Graph& g, const std::string& name, TensorId logits, float step,
                     ChannelRange r = {});
// Into channel `out_channel` of `out` (same pixels as logits).
void soft_argmax_into(Graph& g, const std::string& name, TensorId logits, ChannelRange r,
                      float step, TensorId out, int out_channel);

}  // namespace waft::ops
