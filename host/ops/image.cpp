#include "host/ops/image.hpp"

#include <algorithm>

#include "host/ops/channels.hpp"

namespace waft::ops {

namespace {

constexpr size_t kGroup = 64;       // fixed: PoCL compiles one work-group function per local size
constexpr int kWindowRun = 16;      // WINDOW_RUN in kernels/image.cl
constexpr size_t kWindowGroup = 8;  // runs of a row per work-group
constexpr int kNormRun = 16;        // NORM_RUN in kernels/image.cl

// out = the (dy, dx)-shifted window of x, zero outside x (a crop, a pad, or both).
TensorId window(Graph& g, const std::string& name, const char* op, TensorId x, int ho, int wo,
                int dy, int dx) {
  const Shape xs = g.shape(x);
  require(ho > 0 && wo > 0, op, name, "empty output");
  const Shape os{xs.n, ho, wo, xs.c};
  require_int_range(std::max(xs.numel(), os.numel()), op, name);
  const TensorId y = g.tensor(name, os);
  const bool cpu = g.tuning().conv == KernelStyle::CPU;
  NodeDesc node;
  node.name = name;
  node.family = "image";
  node.kernel = cpu ? "window_cpu" : "window_gpu";
  node.args = {Arg::in(x),       Arg::integer(xs.h), Arg::integer(xs.w), Arg::integer(xs.c),
               Arg::out(y),      Arg::integer(os.n), Arg::integer(ho),   Arg::integer(wo),
               Arg::integer(dy), Arg::integer(dx)};
  if (cpu) {  // a work-item per run of kWindowRun pixels of a row
    row_launch(node, size_t(ceil_div(wo, kWindowRun)), size_t(ho), size_t(os.n), kWindowGroup);
  } else {
    node.global = {round_up(os.numel(), kGroup)};
    node.local = {kGroup};
  }
  g.add_node(std::move(node));
  return y;
}

}  // namespace

Padding pad_to_multiple(int h, int w, int multiple) {
  if (h <= 0 || w <= 0 || multiple <= 0)
    throw Error("pad_to_multiple: sizes and multiple must be positive");
  const int ph = ceil_div(h, multiple) * multiple - h, pw = ceil_div(w, multiple) * multiple - w;
  Padding p;
  p.top = ph / 2;
  p.bottom = ph - p.top;
  p.left = pw / 2;
  p.right = pw - p.left;
  return p;
}

TensorId normalize_pad(Graph& g, const std::string& name, TensorId rgb, const Padding& p) {
  const Shape s = g.shape(rgb);
  const TensorId y = g.tensor(name, Shape{s.n, p.padded_h(s.h), p.padded_w(s.w), 3});
  normalize_pad_into(g, name, rgb, p, y, 0, 1);
  return y;
}

void normalize_pad_into(Graph& g, const std::string& name, TensorId rgb, const Padding& p,
                        TensorId out, int batch_offset, int batch_stride) {
  const Shape s = g.shape(rgb), os = g.shape(out);
  require(s.c == 3, "normalize_pad", name, "input " + s.str() + " is not RGB (3 channels)");
  require(p.top >= 0 && p.bottom >= 0 && p.left >= 0 && p.right >= 0, "normalize_pad", name,
          "negative padding");
  const int hp = p.padded_h(s.h), wp = p.padded_w(s.w);
  require(os.h == hp && os.w == wp && os.c == 3, "normalize_pad", name,
          "output " + os.str() + " is not [*, " + std::to_string(hp) + ", " + std::to_string(wp) +
              ", 3]");
  require(batch_offset >= 0 && batch_stride >= 1 && (s.n - 1) * batch_stride + batch_offset < os.n,
          "normalize_pad", name,
          "batch items " + std::to_string(batch_offset) + " + n*" + std::to_string(batch_stride) +
              " for n < " + std::to_string(s.n) + " exceed output " + os.str());
  require_int_range(std::max(s.numel(), os.numel()), "normalize_pad", name);
  NodeDesc node;
  node.name = name;
  node.family = "image";
  const bool cpu = g.tuning().conv == KernelStyle::CPU;
  node.kernel = cpu ? "normalize_pad_cpu" : "normalize_pad";
  node.args = {Arg::in(rgb),
               Arg::integer(s.n),
               Arg::integer(s.h),
               Arg::integer(s.w),
               Arg::out(out),
               Arg::integer(hp),
               Arg::integer(wp),
               Arg::integer(p.top),
               Arg::integer(p.left),
               Arg::integer(batch_offset),
               Arg::integer(batch_stride)};
  const size_t pixels = size_t(s.n) * hp * wp;
  if (cpu) {  // a work-item per run of kNormRun pixels of a row
    row_launch(node, size_t(ceil_div(wp, kNormRun)), size_t(hp), size_t(s.n), kWindowGroup);
  } else {
    node.global = {round_up(pixels, kGroup)};
    node.local = {kGroup};
  }
  node.flops = 9.0 * pixels;
  g.add_node(std::move(node));
}

TensorId crop(Graph& g, const std::string& name, TensorId x, int top, int left, int h, int w) {
  const Shape s = g.shape(x);
  require(top >= 0 && left >= 0 && h > 0 && w > 0 && top + h <= s.h && left + w <= s.w, "crop",
          name,
          std::to_string(h) + "x" + std::to_string(w) + " at (" + std::to_string(top) + ", " +
              std::to_string(left) + ") does not fit in " + s.str());
  return window(g, name, "crop", x, h, w, top, left);
}

TensorId unpad(Graph& g, const std::string& name, TensorId x, const Padding& p) {
  const Shape s = g.shape(x);
  return crop(g, name, x, p.top, p.left, s.h - p.top - p.bottom, s.w - p.left - p.right);
}

TensorId zero_pad(Graph& g, const std::string& name, TensorId x, const Padding& p) {
  const Shape s = g.shape(x);
  require(p.top >= 0 && p.bottom >= 0 && p.left >= 0 && p.right >= 0, "zero_pad", name,
          "negative padding");
  return window(g, name, "zero_pad", x, p.padded_h(s.h), p.padded_w(s.w), -p.top, -p.left);
}

}  // namespace waft::ops
