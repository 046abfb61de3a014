// Resampling of channels-last maps (kernels/resize.cl). The variant follows Tuning::conv (CPU: a
// work-item per output pixel or, bilinear, per run of 8 pixels of a row, vectorised over
// channels; Tiled/GPU: a work-item per element).
#pragma once

#include "host/ops/op_util.hpp"

namespace waft::ops {

// --- bilinear, align_corners=True ------------------------------------------------------------
// src = dst * (in - 1) / (out - 1) per axis (src = 0 when out == 1), no antialiasing: the
// image -> (14h, 14w) resize and the DPT x2 upsample (PyTorch's align_corners=True with
// scale_factor=2 uses the same size-based ratio).

// A new tensor [N, out_h, out_w, C].
TensorId resize_bilinear(Graph& g, const std::string& name, TensorId x, int out_h, int out_w);
// Into channels [out_channel_offset, out_channel_offset + C) of `out` [N, out_h, out_w, >= C]
// (the output size is out's H x W); the other channels keep their values.
void resize_bilinear_into(Graph& g, const std::string& name, TensorId x, TensorId out,
                          int out_channel_offset = 0);

// --- bicubic, PyTorch semantics for a given scale factor ----------------------------------------
// src = ratio * (dst + 0.5) - 0.5 with ratio = 1/scale_factor (what PyTorch uses when a
// scale_factor is passed, align_corners=False), A = -0.75, taps floor(src)-1 .. floor(src)+2
// clamped to the grid, src itself not clamped (it is negative near the border when enlarging).

// PyTorch's ratio for a scale factor: float(1 / scale_factor).
float bicubic_ratio(double scale_factor);
// The DINOv2 pos-embed ratio for `tokens` output rows (or columns) from a `grid`-sized stored
// grid: scale_factor = (tokens + offset) / grid, with interpolate_offset 0.1.
float pos_embed_ratio(int tokens, int grid = 37, double offset = 0.1);

// A grid of h x w pixels stored row-major from pixel `pixel_offset` of each batch item of a
// tensor (a [N, 1, T, C] token sequence holding a class token in front, for instance).
// h == 0 means the whole tensor: its own H x W from pixel 0.
struct PixelGrid {
  int h = 0, w = 0;
  int pixel_offset = 0;
};

// A new tensor [N, out_h, out_w, C].
TensorId resize_bicubic(Graph& g, const std::string& name, TensorId x, int out_h, int out_w,
                        float ratio_h, float ratio_w);
// From grid `in` of x into grid `out_grid` of `out` (channels [out_channel_offset,
// out_channel_offset + C)). ratio_h applies to rows, ratio_w to columns.
void resize_bicubic_into(Graph& g, const std::string& name, TensorId x, TensorId out, float ratio_h,
                         float ratio_w, PixelGrid in = {}, PixelGrid out_grid = {},
                         int out_channel_offset = 0);

}  // namespace waft::ops
