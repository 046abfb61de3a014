// disp_warp (kernels/warp.cl): bilinear sampling of a feature map at positions shifted by a
// disparity map of the same resolution, with the official coordinate convention
//   x_s = (j - d[i, j]) * W/(W-1) - 0.5,   y_s = i * H/(H-1) - 0.5
// (rows are resampled too; d = 0 is not the identity), zero padding without renormalisation.
// H and W must both be at least 2: the official code divides by W-1 and H-1 and yields NaN
// for a single row or column, so such maps are refused with an error rather than given an
// invented meaning. (The network's half-resolution maps are at least 8 x 8.)
// The variant follows Tuning::conv (CPU: a work-item per pixel, vectorised over channels;
// Tiled/GPU: a work-item per element).
#pragma once

#include "host/ops/op_util.hpp"

namespace waft::ops {

// A new tensor [N, H, W, C] = fmap [N, H, W, C] warped by channel 0 of disp [N, H, W, >= 1].
TensorId disp_warp(Graph& g, const std::string& name, TensorId fmap, TensorId disp);

// Writes channels [out_channel_offset, out_channel_offset + C) of `out` [N, H, W, >= C]; the
// disparity is channel `disp_channel` of `disp`. The other channels of out keep their values.
void disp_warp_into(Graph& g, const std::string& name, TensorId fmap, TensorId disp, TensorId out,
                    int out_channel_offset = 0, int disp_channel = 0);

}  // namespace waft::ops
