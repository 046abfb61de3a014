#include "host/ops/layout.hpp"

namespace waft::ops {

namespace {

constexpr size_t kLocalC = 16;
constexpr int kCpuTokens = 16;  // COPY3D_TOKENS in kernels/layout.cl

// Highest element a strided walk touches, plus one.
size_t extent(const Strided3d& s, int N, int T, int C) {
  return size_t(s.offset) + size_t(N - 1) * s.batch_stride + size_t(T - 1) * s.token_stride + C;
}

}  // namespace

void copy3d(Graph& g, const std::string& name, TensorId src, const Strided3d& s, TensorId dst,
            const Strided3d& d, int N, int T, int C) {
  require(N > 0 && T > 0 && C > 0, "copy3d", name, "empty extent");
  require(extent(s, N, T, C) <= g.shape(src).numel(), "copy3d", name,
          "reads past the end of " + g.shape(src).str());
  require(extent(d, N, T, C) <= g.shape(dst).numel(), "copy3d", name,
          "writes past the end of " + g.shape(dst).str());
  NodeDesc node;
  node.name = name;
  node.family = "layout";
  // The variant follows Tuning::conv (kernels/layout.cl).
  const bool cpu = g.tuning().conv == KernelStyle::CPU;
  node.kernel = cpu ? "copy3d_cpu" : "copy3d_gpu";
  node.args = {Arg::in(src),
               Arg::integer(s.offset),
               Arg::integer(s.batch_stride),
               Arg::integer(s.token_stride),
               Arg::out(dst),
               Arg::integer(d.offset),
               Arg::integer(d.batch_stride),
               Arg::integer(d.token_stride),
               Arg::integer(N),
               Arg::integer(T),
               Arg::integer(C)};
  if (cpu) {
    node.global = {round_up(size_t(ceil_div(T, kCpuTokens)), kLocalC), size_t(N)};
    node.local = {kLocalC, 1};
  } else {
    node.global = {round_up(C, kLocalC), size_t(T), size_t(N)};
    node.local = {kLocalC, 1, 1};
  }
  g.add_node(std::move(node));
}

TensorId assemble_tokens(Graph& g, const std::string& name, TensorId cls, TensorId patch,
                         TensorId pos) {
  const Shape ps = g.shape(patch);
  const int C = ps.c, T = 1 + ps.h * ps.w, N = ps.n;
  require(g.shape(cls).numel() == size_t(C), "assemble_tokens", name, "class token is not [C]");
  require(g.shape(pos).numel() == size_t(T) * C, "assemble_tokens", name,
          "positional embedding " + g.shape(pos).str() + " is not [1 + h*w, C]");
  const TensorId out = g.tensor(name, Shape{N, 1, T, C});
  NodeDesc node;
  node.name = name;
  node.family = "layout";
  node.kernel = "assemble_tokens";
  node.args = {Arg::in(cls),    Arg::in(patch),  Arg::in(pos),   Arg::out(out),
               Arg::integer(N), Arg::integer(T), Arg::integer(C)};
  node.global = {round_up(C, kLocalC), size_t(T), size_t(N)};
  node.local = {kLocalC, 1, 1};
  node.flops = double(N) * T * C;
  g.add_node(std::move(node));
  return out;
}

}  // namespace waft::ops
