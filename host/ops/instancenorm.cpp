#include "host/ops/instancenorm.hpp"

#include "host/program_cache.hpp"

namespace waft::ops {

namespace {
constexpr int kApplyPixels = 16;  // APPLY_PIXELS in kernels/instancenorm.cl
constexpr size_t kBlocksPerGroup = 4;
constexpr size_t kCombineGroup = 16;
constexpr size_t kApplyGroup = 16;  // pixel blocks a group of the apply kernel

int hw_of(const Shape& s) {
  return s.h * s.w;
}
}  // namespace

TensorId instance_norm_stats(Graph& g, const std::string& name, TensorId x, float eps) {
  const Shape s = g.shape(x);
  require(eps > 0, "instance_norm", name, "eps must be positive");
  const int HW = hw_of(s), C = s.c;
  const int nblocks = ceil_div(HW, kInstanceNormBlock);
  // Float whatever the storage (kernels/instancenorm.cl says why).
  const TensorId stats = g.tensor(name + ".stats", Shape{s.n, 1, 1, 2 * C}, DType::F32);
  // A map that fits one block writes the final statistics from the first kernel.
  const bool single = nblocks == 1;
  const TensorId partial =
      single ? stats : g.tensor(name + ".partial", Shape{s.n, 1, nblocks, 2 * C}, DType::F32);

  NodeDesc part;
  part.name = name + (single ? ".stats" : ".partial");
  part.family = "instancenorm";
  part.kernel = "instnorm_partial";
  // One program for the family's three kernels (instance_norm_apply passes the same options).
  const std::string options = wide_loads_option(g.device().info());
  part.options = options;
  part.args = {Arg::in(x),
               Arg::out_f32(partial),
               Arg::integer(HW),
               Arg::integer(C),
               Arg::integer(kInstanceNormBlock),
               Arg::integer(single),
               Arg::real(eps)};
  part.local = {kBlocksPerGroup, 1};
  part.global = {round_up(nblocks, kBlocksPerGroup), size_t(s.n)};
  part.flops = 5.0 * s.numel();
  g.add_node(std::move(part));

  if (!single) {
    NodeDesc comb;
    comb.name = name + ".stats";
    comb.family = "instancenorm";
    comb.kernel = "instnorm_combine";
    comb.options = options;
    comb.args = {Arg::in_f32(partial),
                 Arg::out_f32(stats),
                 Arg::integer(HW),
                 Arg::integer(C),
                 Arg::integer(kInstanceNormBlock),
                 Arg::real(eps)};
    comb.local = {kCombineGroup, 1};
    comb.global = {round_up(C, kCombineGroup), size_t(s.n)};
    comb.flops = 6.0 * nblocks * C * s.n;
    g.add_node(std::move(comb));
  }
  return stats;
}

TensorId instance_norm_apply(Graph& g, const std::string& name, TensorId x, TensorId stats,
                             Act act) {
  const Shape s = g.shape(x), ss = g.shape(stats);
  require(ss == (Shape{s.n, 1, 1, 2 * s.c}), "instance_norm", name,
          "statistics " + ss.str() + " do not match input " + s.str() + " (expected [" +
              std::to_string(s.n) + ",1,1," + std::to_string(2 * s.c) + "])");
  const int HW = hw_of(s);
  const TensorId y = g.tensor(name, s);
  NodeDesc node;
  node.name = name;
  node.family = "instancenorm";
  node.kernel = "instnorm_apply";
  node.options = wide_loads_option(g.device().info());  // as instance_norm_stats's kernels
  node.args = {Arg::in(x),       Arg::in_f32(stats), Arg::out(y),
               Arg::integer(HW), Arg::integer(s.c),  Arg::integer(static_cast<int>(act))};
  node.variant = "act=" + std::to_string(static_cast<int>(act));
  const size_t group = group_1d(g, kApplyGroup);
  node.local = {group, 1};
  node.global = {round_up(ceil_div(HW, kApplyPixels), group), size_t(s.n)};
  node.flops = (act == Act::None ? 2.0 : 6.0) * s.numel();
  node.fused_ops = act != Act::None;
  node.fused_bytes = node.fused_ops * 2.0 * s.numel() * g.storage_bytes();
  g.add_node(std::move(node));
  return y;
}

TensorId instance_norm(Graph& g, const std::string& name, TensorId x, float eps, Act act) {
  return instance_norm_apply(g, name, x, instance_norm_stats(g, name, x, eps), act);
}

}  // namespace waft::ops
