#include "host/ops/tiling.hpp"

#include <cmath>

namespace waft::ops {

namespace {

constexpr size_t kLocalC = 16;

NodeDesc grid_node(const std::string& name, const std::string& kernel, int C, int w, int h) {
  NodeDesc n;
  n.name = name;
  n.family = "tiling";
  n.kernel = kernel;
  n.global = {round_up(C, kLocalC), size_t(w), size_t(h)};
  n.local = {kLocalC, 1, 1};
  return n;
}

}  // namespace

void crop_at(Graph& g, const std::string& name, TensorId src, TensorId origin, TensorId dst) {
  const Shape s = g.shape(src), d = g.shape(dst);
  require(s.n == 1 && d.n == 1 && s.c == d.c && d.h <= s.h && d.w <= s.w, "crop_at", name,
          "tile " + d.str() + " does not fit " + s.str());
  require(g.shape(origin).numel() == 3, "crop_at", name,
          "origin is not (row, column, multiplicity)");
  NodeDesc n = grid_node(name, "crop_at", d.c, d.w, d.h);
  n.args = {Arg::in(src),      Arg::integer(s.w), Arg::in_f32(origin), Arg::out(dst),
            Arg::integer(d.h), Arg::integer(d.w), Arg::integer(d.c)};
  g.add_node(std::move(n));
}

void blend_at(Graph& g, const std::string& name, TensorId tile, TensorId window, TensorId origin,
              TensorId acc) {
  const Shape t = g.shape(tile), a = g.shape(acc), w = g.shape(window);
  require(t.n == 1 && a.n == 1 && t.c == a.c && t.h <= a.h && t.w <= a.w, "blend_at", name,
          "tile " + t.str() + " does not fit " + a.str());
  require(w.h == t.h && w.w == t.w && w.c == 1, "blend_at", name,
          "window " + w.str() + " is not [th, tw, 1]");
  NodeDesc n = grid_node(name, "blend_at", t.c, t.w, t.h);
  n.args = {Arg::in(tile),     Arg::in(window),   Arg::in_f32(origin), Arg::inout_f32(acc),
            Arg::integer(a.w), Arg::integer(t.h), Arg::integer(t.w),   Arg::integer(t.c)};
  n.flops = 2.0 * t.numel();
  g.add_node(std::move(n));
}

TensorId divide_by(Graph& g, const std::string& name, TensorId x, TensorId w) {
  const Shape s = g.shape(x);
  require(g.shape(w).pixels() == s.pixels() && g.shape(w).c == 1, "divide_by", name,
          "weights " + g.shape(w).str() + " do not match " + s.str());
  const TensorId y = g.tensor(name, s);
  NodeDesc n;
  n.name = name;
  n.family = "tiling";
  n.kernel = "divide_by";
  n.args = {Arg::in_f32(x), Arg::in_f32(w), Arg::out(y), Arg::integer(int(s.pixels())),
            Arg::integer(s.c)};
  n.global = {round_up(s.c, kLocalC), s.pixels()};
  n.local = {kLocalC, 1};
  n.flops = double(s.numel());
  g.add_node(std::move(n));
  return y;
}

void zero(Graph& g, const std::string& name, TensorId x) {
  const int count = int(g.shape(x).numel());
  NodeDesc n;
  n.name = name;
  n.family = "tiling";
  n.kernel = "zero";
  n.args = {Arg::out_f32(x), Arg::integer(count)};
  const size_t group = group_1d(g, 256);
  n.global = {round_up(count, group)};
  n.local = {group};
  g.add_node(std::move(n));
}

std::vector<float> gaussian_window(int th, int tw) {
  std::vector<float> w(size_t(th) * tw);
  const double cy = (th - 1) / 2.0, cx = (tw - 1) / 2.0, sy = th / 4.0, sx = tw / 4.0;
  for (int y = 0; y < th; ++y)
    for (int x = 0; x < tw; ++x)
      w[size_t(y) * tw + x] = float(
          std::exp(-((y - cy) * (y - cy) / (2 * sy * sy) + (x - cx) * (x - cx) / (2 * sx * sx))));
  return w;
}

}  // namespace waft::ops
