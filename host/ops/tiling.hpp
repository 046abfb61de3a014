// Tiled inference helpers (kernels/tiling.cl). The tile origin is a [1,1,1,3] tensor holding
// (row, column, multiplicity) as floats, written by the host before each tile. The origin and
// the accumulators (acc, weights) are F32 tensors whatever the graph's storage: half would round
// origins above 2048 and sums of several tiles' disparities to a quarter pixel.
#pragma once

#include "host/ops/op_util.hpp"

namespace waft::ops {

// dst [1, th, tw, C] = src [1, H, W, C] at the origin; the host keeps the tile inside src.
void crop_at(Graph& g, const std::string& name, TensorId src, TensorId origin, TensorId dst);
// acc [1, H, W, C] (+)= multiplicity * tile [1, th, tw, C] * window [1, th, tw, 1] at the origin
// (with tile = the window and window = ones: the weights).
void blend_at(Graph& g, const std::string& name, TensorId tile, TensorId window, TensorId origin,
              TensorId acc);
// y [.., C] = x [.., C] / w [.., 1] per pixel (x and w F32; y in the graph's storage).
TensorId divide_by(Graph& g, const std::string& name, TensorId x, TensorId w);
// x = 0 (an F32 accumulator), in place.
void zero(Graph& g, const std::string& name, TensorId x);

// The official Gaussian window of a th x tw tile: exp(-((y-cy)^2/(2 sy^2) + (x-cx)^2/(2 sx^2)))
// with cy = (th-1)/2, cx = (tw-1)/2, sy = th/4, sx = tw/4.
std::vector<float> gaussian_window(int th, int tw);

}  // namespace waft::ops
