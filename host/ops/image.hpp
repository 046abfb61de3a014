// Input normalisation and padding, output cropping, zero-padding (kernels/image.cl).
#pragma once

#include "host/ops/op_util.hpp"

namespace waft::ops {

// Pixels added on each side. The padded size is h + top + bottom by w + left + right.
struct Padding {
  int top = 0, bottom = 0, left = 0, right = 0;
  int padded_h(int h) const { return h + top + bottom; }
  int padded_w(int w) const { return w + left + right; }
};

// The official Padder: pad to the next multiple (16), the floor half before (top, left) and the
// rest after. 85 x 117 -> top 5, bottom 6, left 5, right 6 (96 x 128).
Padding pad_to_multiple(int h, int w, int multiple = 16);

// RGB values 0..255 [N, H, W, 3] -> a new [N, Hp, Wp, 3]: (x/255 - mean)/std with ImageNet mean
// (0.485, 0.456, 0.406) and std (0.229, 0.224, 0.225), zero (the mean colour) outside.
TensorId normalize_pad(Graph& g, const std::string& name, TensorId rgb, const Padding& p);
// Into batch items n * batch_stride + batch_offset of out [>= ..., Hp, Wp, 3]: with stride 2 and
// offsets 0 and 1, the left and right images form the encoder's interleaved batch
// (b0-left, b0-right, b1-left, ...). Every pixel of those items is written.
void normalize_pad_into(Graph& g, const std::string& name, TensorId rgb, const Padding& p,
                        TensorId out, int batch_offset = 0, int batch_stride = 1);

// A new tensor [N, h, w, C]: x[:, top:top+h, left:left+w, :].
TensorId crop(Graph& g, const std::string& name, TensorId x, int top, int left, int h, int w);
// The official unpad: removes `p` from a padded map (crop to Hp - top - bottom x Wp - left -
// right at (top, left)).
TensorId unpad(Graph& g, const std::string& name, TensorId x, const Padding& p);

// A new tensor [N, H + top + bottom, W + left + right, C] with x at (top, left) and zeros
// around.
TensorId zero_pad(Graph& g, const std::string& name, TensorId x, const Padding& p);

}  // namespace waft::ops
