#include "host/ops/resize.hpp"

#include <algorithm>
#include <climits>

#include "host/ops/channels.hpp"

namespace waft::ops {

namespace {

constexpr size_t kGroup = 64;     // fixed: PoCL compiles one work-group function per local size
constexpr size_t kRowGroup = 16;  // bilinear_cpu: runs of a row per work-group
constexpr int kBilinearRun = 8;   // BILINEAR_RUN in kernels/resize.cl: output pixels a work-item

// Resolves a PixelGrid against a tensor's shape and checks that it fits.
PixelGrid resolve(PixelGrid v, const Shape& s, const std::string& name, const std::string& what) {
  if (v.h == 0) v = PixelGrid{s.h, s.w, 0};
  require(
      v.h > 0 && v.w > 0 && v.pixel_offset >= 0 &&
          v.pixel_offset + static_cast<long long>(v.h) * v.w <= static_cast<long long>(s.h) * s.w,
      "resize_bicubic", name,
      what + " grid " + std::to_string(v.h) + "x" + std::to_string(v.w) + " at pixel " +
          std::to_string(v.pixel_offset) + " does not fit in " + s.str());
  return v;
}

}  // namespace

TensorId resize_bilinear(Graph& g, const std::string& name, TensorId x, int out_h, int out_w) {
  Shape s = g.shape(x);
  require(out_h > 0 && out_w > 0, "resize_bilinear", name, "empty output size");
  s.h = out_h;
  s.w = out_w;
  const TensorId y = g.tensor(name, s);
  resize_bilinear_into(g, name, x, y, 0);
  return y;
}

void resize_bilinear_into(Graph& g, const std::string& name, TensorId x, TensorId out,
                          int out_channel_offset) {
  const Shape xs = g.shape(x), os = g.shape(out);
  require(xs.n == os.n, "resize_bilinear", name,
          "batch of input " + xs.str() + " and output " + os.str() + " differ");
  require(out_channel_offset >= 0 && out_channel_offset + xs.c <= os.c, "resize_bilinear", name,
          "channels [" + std::to_string(out_channel_offset) + ", " +
              std::to_string(out_channel_offset + xs.c) + ") exceed output " + os.str());
  require(x != out, "resize_bilinear", name, "cannot resize in place");
  require_int_range(std::max(xs.numel(), os.numel()), "resize_bilinear", name);
  // The exact source positions multiply an output index by the input extent less one in int.
  require(static_cast<long long>(os.h) * std::max(xs.h - 1, 0) <= INT_MAX &&
              static_cast<long long>(os.w) * std::max(xs.w - 1, 0) <= INT_MAX,
          "resize_bilinear", name,
          xs.str() + " -> " + os.str() + " is too large for the kernel's integer positions");
  const bool cpu = g.tuning().conv == KernelStyle::CPU;
  NodeDesc node;
  node.name = name;
  node.family = "resize";
  node.kernel = cpu ? "bilinear_cpu" : "bilinear_gpu";
  node.args = {Arg::in(x),         Arg::integer(xs.n), Arg::integer(xs.h),
               Arg::integer(xs.w), Arg::integer(xs.c), Arg::out(out),
               Arg::integer(os.h), Arg::integer(os.w), Arg::integer(out_channel_offset),
               Arg::integer(os.c)};
  const size_t pixels = size_t(os.n) * os.h * os.w;
  if (cpu) {
    row_launch(node, size_t(ceil_div(os.w, kBilinearRun)), size_t(os.h), size_t(os.n), kRowGroup);
  } else {
    node.global = {round_up(pixels * xs.c, kGroup)};
    node.local = {kGroup};
  }
  node.flops = 7.0 * pixels * xs.c;
  g.add_node(std::move(node));
}

float bicubic_ratio(double scale_factor) {
  if (!(scale_factor > 0)) throw Error("bicubic_ratio: scale factor must be positive");
  return static_cast<float>(1.0 / scale_factor);
}

float pos_embed_ratio(int tokens, int grid, double offset) {
  return bicubic_ratio((tokens + offset) / grid);
}

TensorId resize_bicubic(Graph& g, const std::string& name, TensorId x, int out_h, int out_w,
                        float ratio_h, float ratio_w) {
  Shape s = g.shape(x);
  require(out_h > 0 && out_w > 0, "resize_bicubic", name, "empty output size");
  s.h = out_h;
  s.w = out_w;
  const TensorId y = g.tensor(name, s);
  resize_bicubic_into(g, name, x, y, ratio_h, ratio_w);
  return y;
}

void resize_bicubic_into(Graph& g, const std::string& name, TensorId x, TensorId out, float ratio_h,
                         float ratio_w, PixelGrid in, PixelGrid out_grid, int out_channel_offset) {
  const Shape xs = g.shape(x), os = g.shape(out);
  require(xs.n == os.n, "resize_bicubic", name,
          "batch of input " + xs.str() + " and output " + os.str() + " differ");
  require(out_channel_offset >= 0 && out_channel_offset + xs.c <= os.c, "resize_bicubic", name,
          "channels [" + std::to_string(out_channel_offset) + ", " +
              std::to_string(out_channel_offset + xs.c) + ") exceed output " + os.str());
  require(ratio_h > 0 && ratio_w > 0, "resize_bicubic", name, "ratios must be positive");
  require(x != out, "resize_bicubic", name, "cannot resize in place");
  require_int_range(std::max(xs.numel(), os.numel()), "resize_bicubic", name);
  in = resolve(in, xs, name, "input");
  out_grid = resolve(out_grid, os, name, "output");
  const bool cpu = g.tuning().conv == KernelStyle::CPU;
  NodeDesc node;
  node.name = name;
  node.family = "resize";
  node.kernel = cpu ? "bicubic_cpu" : "bicubic_gpu";
  node.args = {Arg::in(x),
               Arg::integer(xs.n),
               Arg::integer(in.h),
               Arg::integer(in.w),
               Arg::integer(xs.c),
               Arg::integer(in.pixel_offset),
               Arg::integer(xs.h * xs.w),
               Arg::integer(xs.c),
               Arg::out(out),
               Arg::integer(out_grid.h),
               Arg::integer(out_grid.w),
               Arg::integer(out_grid.pixel_offset),
               Arg::integer(os.h * os.w),
               Arg::integer(out_channel_offset),
               Arg::integer(os.c),
               Arg::real(ratio_h),
               Arg::real(ratio_w)};
  const size_t pixels = size_t(os.n) * out_grid.h * out_grid.w;
  node.global = {round_up(cpu ? pixels : pixels * xs.c, kGroup)};
  node.local = {kGroup};
  node.flops = 40.0 * pixels * xs.c;
  g.add_node(std::move(node));
}

}  // namespace waft::ops
