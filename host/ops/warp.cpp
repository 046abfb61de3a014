#include "host/ops/warp.hpp"

#include <algorithm>

#include "host/ops/channels.hpp"

namespace waft::ops {

namespace {
constexpr size_t kGroup = 64;     // fixed: PoCL compiles one work-group function per local size
constexpr size_t kRowGroup = 16;  // warp_cpu: pixels of a row per work-group
}  // namespace

TensorId disp_warp(Graph& g, const std::string& name, TensorId fmap, TensorId disp) {
  const TensorId y = g.tensor(name, g.shape(fmap));
  disp_warp_into(g, name, fmap, disp, y, 0, 0);
  return y;
}

void disp_warp_into(Graph& g, const std::string& name, TensorId fmap, TensorId disp, TensorId out,
                    int out_channel_offset, int disp_channel) {
  const Shape fs = g.shape(fmap), ds = g.shape(disp), os = g.shape(out);
  require(fs.h >= 2 && fs.w >= 2, "disp_warp", name,
          "feature map " + fs.str() +
              " needs H >= 2 and W >= 2 (the official grid normalisation divides by H-1 and W-1)");
  require(ds.n == fs.n && ds.h == fs.h && ds.w == fs.w, "disp_warp", name,
          "disparity " + ds.str() + " and feature map " + fs.str() + " differ in pixels");
  require(disp_channel >= 0 && disp_channel < ds.c, "disp_warp", name,
          "disparity channel " + std::to_string(disp_channel) + " outside " + ds.str());
  require(os.n == fs.n && os.h == fs.h && os.w == fs.w, "disp_warp", name,
          "output " + os.str() + " and feature map " + fs.str() + " differ in pixels");
  require(out_channel_offset >= 0 && out_channel_offset + fs.c <= os.c, "disp_warp", name,
          "channels [" + std::to_string(out_channel_offset) + ", " +
              std::to_string(out_channel_offset + fs.c) + ") exceed output " + os.str());
  require(out != fmap && out != disp, "disp_warp", name, "cannot warp in place");
  require_int_range(std::max(fs.numel(), os.numel()), "disp_warp", name);
  const bool cpu = g.tuning().conv == KernelStyle::CPU;
  NodeDesc node;
  node.name = name;
  node.family = "warp";
  node.kernel = cpu ? "warp_cpu" : "warp_gpu";
  const float sx = static_cast<float>(double(fs.w) / (fs.w - 1));
  const float sy = static_cast<float>(double(fs.h) / (fs.h - 1));
  node.args = {Arg::in(fmap),
               Arg::integer(fs.n),
               Arg::integer(fs.h),
               Arg::integer(fs.w),
               Arg::integer(fs.c),
               Arg::in(disp),
               Arg::integer(disp_channel),
               Arg::integer(ds.c),
               Arg::real(sx),
               Arg::real(sy),
               Arg::out(out),
               Arg::integer(out_channel_offset),
               Arg::integer(os.c)};
  const size_t pixels = fs.pixels();
  if (cpu) {
    row_launch(node, size_t(fs.w), size_t(fs.h), size_t(fs.n), kRowGroup);
  } else {
    node.global = {round_up(pixels * fs.c, kGroup)};
    node.local = {kGroup};
  }
  node.flops = 7.0 * pixels * fs.c;
  g.add_node(std::move(node));
}

}  // namespace waft::ops
