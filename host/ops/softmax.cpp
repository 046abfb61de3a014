#include "host/ops/softmax.hpp"

#include <algorithm>

#include "host/program_cache.hpp"

namespace waft::ops {

namespace {

constexpr size_t kGroup = 64;  // fixed: PoCL compiles one work-group function per local size
// PICK_PIXELS in kernels/softmax.cl: pixels a work-item of softmax_pick_cpu and soft_argmax_cpu.
constexpr int kPickPixels = 16;

// The common part of the three kernels: validated shapes and the node skeleton.
NodeDesc reduction_node(Graph& g, const std::string& name, const char* op, const char* kernel,
                        TensorId x, const ChannelRange& r, int& count, TensorId out, int out_offset,
                        int out_count) {
  const Shape xs = g.shape(x), os = g.shape(out);
  count = checked_range(r, xs.c, op, name, "input");
  require(os.n == xs.n && os.h == xs.h && os.w == xs.w, op, name,
          "output " + os.str() + " and input " + xs.str() + " differ in pixels");
  checked_range({out_offset, out_count}, os.c, op, name, "output");
  require_int_range(std::max(xs.numel(), os.numel()), op, name);
  NodeDesc node;
  node.name = name;
  node.family = "softmax";
  node.kernel = kernel;
  node.global = {round_up(xs.pixels(), kGroup)};
  node.local = {kGroup};
  // On every kernel of the family, so that they share one program (soft_argmax_cpu prefetches).
  node.options = prefetch_option(g.device().info());
  return node;
}

// On CPU-style devices, the *_cpu variant: kPickPixels pixels a work-item.
void use_pixel_blocks(Graph& g, NodeDesc& node, const char* cpu_kernel, size_t pixels) {
  if (g.tuning().conv != KernelStyle::CPU) return;
  node.kernel = cpu_kernel;
  node.global = {round_up(size_t(ceil_div(int(pixels), kPickPixels)), kGroup)};
}

}  // namespace

TensorId softmax_channels(Graph& g, const std::string& name, TensorId x, ChannelRange r) {
  Shape s = g.shape(x);
  s.c = checked_range(r, s.c, "softmax", name, "input");
  const TensorId y = g.tensor(name, s);
  softmax_channels_into(g, name, x, r, y, 0);
  return y;
}

void softmax_channels_into(Graph& g, const std::string& name, TensorId x, ChannelRange r,
                           TensorId out, int out_channel_offset) {
  int count = 0;
  const int n_out = checked_range(r, g.shape(x).c, "softmax", name, "input");
  NodeDesc node = reduction_node(g, name, "softmax", "softmax_range", x, r, count, out,
                                 out_channel_offset, n_out);
  const bool in_place = out == x;
  // In place, every pixel reads its range before writing it: only the identical range is safe.
  require(!in_place || out_channel_offset == r.offset, "softmax", name,
          "in place needs the output range to be the input range");
  const Shape xs = g.shape(x);
  node.args = {in_place ? Arg::inout(x) : Arg::in(x),
               Arg::integer(r.offset),
               Arg::integer(xs.c),
               Arg::integer(count),
               in_place ? Arg::inout(out) : Arg::out(out),
               Arg::integer(out_channel_offset),
               Arg::integer(g.shape(out).c),
               Arg::integer(static_cast<int>(xs.pixels()))};
  node.flops = 4.0 * xs.pixels() * count;
  g.add_node(std::move(node));
}

TensorId softmax_pick(Graph& g, const std::string& name, TensorId x, ChannelRange r, int pick) {
  Shape s = g.shape(x);
  s.c = 1;
  const TensorId y = g.tensor(name, s);
  int count = 0;
  NodeDesc node = reduction_node(g, name, "softmax_pick", "softmax_pick", x, r, count, y, 0, 1);
  require(pick >= 0 && pick < count, "softmax_pick", name,
          "picked channel " + std::to_string(pick) + " outside the " + std::to_string(count) +
              "-channel range");
  const Shape xs = g.shape(x);
  use_pixel_blocks(g, node, "softmax_pick_cpu", xs.pixels());
  node.args = {Arg::in(x),          Arg::integer(r.offset), Arg::integer(xs.c),
               Arg::integer(count), Arg::integer(pick),     Arg::out(y),
               Arg::integer(0),     Arg::integer(1),        Arg::integer(int(xs.pixels()))};
  node.flops = 3.0 * xs.pixels() * count;
  g.add_node(std::move(node));
  return y;
}

float soft_argmax_step(double max_value, int bins) {
  if (bins < 2) throw Error("soft_argmax_step: needs at least 2 bins");
  return static_cast<float>(max_value / (bins - 1));
}

TensorId soft_argmax(Graph& g, const std::string& name, TensorId logits, float step,
                     ChannelRange r) {
  Shape s = g.shape(logits);
  s.c = 1;
  const TensorId y = g.tensor(name, s);
  soft_argmax_into(g, name, logits, r, step, y, 0);
  return y;
}

void soft_argmax_into(Graph& g, const std::string& name, TensorId logits, ChannelRange r,
                      float step, TensorId out, int out_channel) {
  int count = 0;
  require(out != logits, "soft_argmax", name, "cannot write into the logits tensor");
  NodeDesc node =
      reduction_node(g, name, "soft_argmax", "soft_argmax", logits, r, count, out, out_channel, 1);
  const Shape xs = g.shape(logits);
  use_pixel_blocks(g, node, "soft_argmax_cpu", xs.pixels());
  node.args = {Arg::in(logits),
               Arg::integer(r.offset),
               Arg::integer(xs.c),
               Arg::integer(count),
               Arg::real(step),
               Arg::out(out),
               Arg::integer(out_channel),
               Arg::integer(g.shape(out).c),
               Arg::integer(int(xs.pixels()))};
  node.flops = 5.0 * xs.pixels() * count;
  g.add_node(std::move(node));
}

}  // namespace waft::ops
