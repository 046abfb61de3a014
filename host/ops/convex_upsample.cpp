#include "host/ops/convex_upsample.hpp"

#include <algorithm>

#include "host/program_cache.hpp"

namespace waft::ops {

namespace {
constexpr size_t kGroup = 64;      // fixed: PoCL compiles one work-group function per local size
constexpr size_t kRowGroup = 64;   // convex_upsample_cpu: runs of a row a group
constexpr size_t kRun = 4;         // convex_upsample_cpu: low-resolution pixels a work-item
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
  convex_upsample_shared(g, name, mask, mask_offset, p.mask_scale,
                         {{x, xr, out, out_channel_offset, p.multiplier}});
}

namespace {

// The checked kernel arguments of one target: x, x_off, x_ld, C (then, after the mask's, the
// multiplier and y, y_off, y_ld), and its channel count.
struct TargetArgs {
  std::vector<Arg> input, output;
  int channels = 0;
};

TargetArgs target_args(Graph& g, const std::string& name, const ConvexTarget& t, const Shape& ms) {
  const Shape xs = g.shape(t.x), os = g.shape(t.out);
  const int C = checked_range(t.xr, xs.c, "convex_upsample", name, "input");
  require(ms.n == xs.n && ms.h == xs.h && ms.w == xs.w, "convex_upsample", name,
          "mask " + ms.str() + " and input " + xs.str() + " differ in pixels");
  require(os.n == xs.n && os.h == 2 * xs.h && os.w == 2 * xs.w, "convex_upsample", name,
          "output " + os.str() + " is not twice the size of input " + xs.str());
  checked_range({t.out_offset, C}, os.c, "convex_upsample", name, "output");
  require_int_range(std::max({xs.numel(), ms.numel(), os.numel()}), "convex_upsample", name);
  TargetArgs a;
  a.input = {Arg::in(t.x), Arg::integer(t.xr.offset), Arg::integer(xs.c), Arg::integer(C)};
  a.output = {Arg::real(t.multiplier), Arg::out(t.out), Arg::integer(t.out_offset),
              Arg::integer(os.c)};
  a.channels = C;
  return a;
}

}  // namespace

void convex_upsample_shared(Graph& g, const std::string& name, TensorId mask, int mask_offset,
                            float mask_scale, const std::vector<ConvexTarget>& targets) {
  require(!targets.empty() && targets.size() <= 2, "convex_upsample", name,
          "takes one or two targets, not " + std::to_string(targets.size()));
  const Shape ms = g.shape(mask);
  checked_range({mask_offset, kMaskChannels}, ms.c, "convex_upsample", name, "mask");
  std::vector<TargetArgs> args;
  for (const ConvexTarget& t : targets) {
    for (const ConvexTarget& u : targets)
      require(t.out != u.x && t.out != mask, "convex_upsample", name, "cannot upsample in place");
    args.push_back(target_args(g, name, t, ms));
  }
  if (targets.size() == 2) {
    const ConvexTarget &a = targets[0], &b = targets[1];
    require(a.out != b.out || a.out_offset + args[0].channels <= b.out_offset ||
                b.out_offset + args[1].channels <= a.out_offset,
            "convex_upsample", name, "the two targets write the same output channels");
  }
  const Shape xs = g.shape(targets[0].x);
  const size_t pixels = xs.pixels();
  const std::vector<Arg> mask_args = {
      Arg::in(mask),      Arg::integer(mask_offset), Arg::integer(ms.c),   Arg::integer(xs.n),
      Arg::integer(xs.h), Arg::integer(xs.w),        Arg::real(mask_scale)};
  auto launch = [&](const std::string& node_name, const std::vector<size_t>& which, bool cpu) {
    NodeDesc node;
    node.name = node_name;
    node.family = "convex_upsample";
    node.kernel = cpu ? "convex_upsample_cpu" : "convex_upsample_gpu";
    if (cpu) {  // the channel counts as build options (kernels/convex_upsample.cl), the prefetch
      node.options = "-DCONVEX_C=" + std::to_string(args[which[0]].channels) +
                     prefetch_option(g.device().info());
      if (which.size() == 2)
        node.options += " -DPAIR=1 -DCONVEX_C2=" + std::to_string(args[which[1]].channels);
    }
    // CONVEX_ARGS: x, x_off, x_ld, C, mask, m_off, m_ld, N, H, W, scale, mult, y, y_off, y_ld;
    // PAIR: then the second target's x2, x2_off, x2_ld, C2, mult2, y2, y2_off, y2_ld.
    int channels = 0;
    for (size_t k = 0; k < which.size(); ++k) {
      const TargetArgs& a = args[which[k]];
      node.args.insert(node.args.end(), a.input.begin(), a.input.end());
      if (k == 0) node.args.insert(node.args.end(), mask_args.begin(), mask_args.end());
      node.args.insert(node.args.end(), a.output.begin(), a.output.end());
      channels += a.channels;
    }
    if (cpu) {
      row_launch(node, (size_t(xs.w) + kRun - 1) / kRun, size_t(xs.h), size_t(xs.n), kRowGroup);
    } else {
      node.global = {round_up(pixels * 4 * channels, kGroup)};
      node.local = {kGroup};
    }
    // Softmaxes (once a launch) + blends.
    node.flops = pixels * (4.0 * 9 * 4 + 4.0 * 9 * 2 * channels);
    // The mask's 0.25 scale and its softmax over the 9 neighbours, done in the blend (and, for
    // a pair, the second launch's read of the mask and its softmaxes).
    node.fused_ops = 2 * int(which.size());
    node.fused_bytes = node.fused_ops * 2.0 * pixels * 36 * g.storage_bytes();
    g.add_node(std::move(node));
  };
  if (g.tuning().conv == KernelStyle::CPU) {
    if (targets.size() == 2)
      launch(name, {0, 1}, true);
    else
      launch(name, {0}, true);
  } else {
    for (size_t k = 0; k < targets.size(); ++k)
      launch(targets.size() == 1 ? name : name + "." + std::to_string(k), {k}, false);
  }
}

}  // namespace waft::ops
