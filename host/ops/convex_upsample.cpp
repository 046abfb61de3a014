#include "host/ops/convex_upsample.hpp"

#include <algorithm>

namespace waft::ops {

namespace {
constexpr size_t kGroup = 64;      // fixed: PoCL compiles one work-group function per local size
constexpr size_t kRowGroup = 16;   // convex_upsample_cpu: low-resolution pixels of a row a group
constexpr int kMaskChannels = 36;  // 9 neighbours x 2 x 2 sub-pixels
}  // namespace

TensorId convex_upsample(Graph& g, const std::string& name, TensorId x, TensorId mask,
                         ConvexUpsample p) {
  Shape s = g.shape(x);
  s.h *= 2;
  s.w *= 2;
  const TensorId y = g.tensor(name, s);
  convex_upsample_into(g, name, x, {}, mask, 0, y, 0, p);
  return y;
}

void convex_upsample_into(Graph& g, const std::string& name, TensorId x, ChannelRange xr,
                          TensorId mask, int mask_offset, TensorId out, int out_channel_offset,
                          ConvexUpsample p) {
  const Shape xs = g.shape(x), ms = g.shape(mask), os = g.shape(out);
  const int C = checked_range(xr, xs.c, "convex_upsample", name, "input");
  require(ms.n == xs.n && ms.h == xs.h && ms.w == xs.w, "convex_upsample", name,
          "mask " + ms.str() + " and input " + xs.str() + " differ in pixels");
  checked_range({mask_offset, kMaskChannels}, ms.c, "convex_upsample", name, "mask");
  require(os.n == xs.n && os.h == 2 * xs.h && os.w == 2 * xs.w, "convex_upsample", name,
          "output " + os.str() + " is not twice the size of input " + xs.str());
  checked_range({out_channel_offset, C}, os.c, "convex_upsample", name, "output");
  require(out != x && out != mask, "convex_upsample", name, "cannot upsample in place");
  require_int_range(std::max({xs.numel(), ms.numel(), os.numel()}), "convex_upsample", name);
  const bool cpu = g.tuning().conv == KernelStyle::CPU;
  NodeDesc node;
  node.name = name;
  node.family = "convex_upsample";
  node.kernel = cpu ? "convex_upsample_cpu" : "convex_upsample_gpu";
  node.args = {Arg::in(x),
               Arg::integer(xr.offset),
               Arg::integer(xs.c),
               Arg::integer(C),
               Arg::in(mask),
               Arg::integer(mask_offset),
               Arg::integer(ms.c),
               Arg::integer(xs.n),
               Arg::integer(xs.h),
               Arg::integer(xs.w),
               Arg::real(p.mask_scale),
               Arg::real(p.multiplier),
               Arg::out(out),
               Arg::integer(out_channel_offset),
               Arg::integer(os.c)};
  const size_t pixels = xs.pixels();
  if (cpu) {
    row_launch(node, size_t(xs.w), size_t(xs.h), size_t(xs.n), kRowGroup);
  } else {
    node.global = {round_up(pixels * 4 * C, kGroup)};
    node.local = {kGroup};
  }
  node.flops = pixels * (4.0 * 9 * 4 + 4.0 * 9 * 2 * C);  // softmaxes + blends
  // The mask's 0.25 scale and its softmax over the 9 neighbours, done in the blend.
  node.fused_ops = 2;
  node.fused_bytes = 2 * 2.0 * pixels * 36 * g.storage_bytes();
  g.add_node(std::move(node));
}

}  // namespace waft::ops
