#include "host/ops/eltwise.hpp"

namespace waft::ops {

namespace {
constexpr size_t kGroup = 256;
constexpr int kCpuValues = 16;  // EW_VEC in kernels/eltwise.cl

// The variant follows Tuning::conv: 16 values a work-item on CPUs, one on GPUs.
void set_variant(Graph& g, NodeDesc& node, const char* op, int n) {
  const bool cpu = g.tuning().conv == KernelStyle::CPU;
  node.kernel = std::string(op) + (cpu ? "_cpu" : "_gpu");
  const size_t items = cpu ? size_t(ceil_div(n, kCpuValues)) : size_t(n);
  const size_t group = group_1d(g, kGroup);
  node.global = {round_up(items, group)};
  node.local = {group};
}
}  // namespace

TensorId unary(Graph& g, const std::string& name, TensorId x, Act act, float scale, float shift) {
  const Shape s = g.shape(x);
  const TensorId y = g.tensor(name, s);
  const int n = static_cast<int>(s.numel());
  NodeDesc node;
  node.name = name;
  node.family = "eltwise";
  set_variant(g, node, "unary", n);
  node.args = {Arg::in(x),       Arg::out(y),
               Arg::integer(n),  Arg::integer(static_cast<int>(act)),
               Arg::real(scale), Arg::real(shift)};
  node.flops = 2.0 * n;
  g.add_node(std::move(node));
  return y;
}

TensorId add(Graph& g, const std::string& name, TensorId a, TensorId b) {
  const Shape s = g.shape(a);
  require(g.shape(b) == s, "add", name, "shapes differ: " + s.str() + " vs " + g.shape(b).str());
  const TensorId y = g.tensor(name, s);
  const int n = static_cast<int>(s.numel());
  NodeDesc node;
  node.name = name;
  node.family = "eltwise";
  set_variant(g, node, "add", n);
  node.args = {Arg::in(a), Arg::in(b), Arg::out(y), Arg::integer(n)};
  node.flops = n;
  g.add_node(std::move(node));
  return y;
}

}  // namespace waft::ops
