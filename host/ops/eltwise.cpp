#include "host/ops/eltwise.hpp"

namespace waft::ops {

namespace {
constexpr size_t kGroup = 256;
}

TensorId unary(Graph& g, const std::string& name, TensorId x, Act act, float scale, float shift) {
  const Shape s = g.shape(x);
  const TensorId y = g.tensor(name, s);
  const int n = static_cast<int>(s.numel());
  NodeDesc node;
  node.name = name;
  node.family = "eltwise";
  node.kernel = "unary";
  node.args = {Arg::in(x),       Arg::out(y),
               Arg::integer(n),  Arg::integer(static_cast<int>(act)),
               Arg::real(scale), Arg::real(shift)};
  const size_t group = group_1d(g, kGroup);
  node.global = {round_up(n, group)};
  node.local = {group};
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
  node.kernel = "add";
  node.args = {Arg::in(a), Arg::in(b), Arg::out(y), Arg::integer(n)};
  const size_t group = group_1d(g, kGroup);
  node.global = {round_up(n, group)};
  node.local = {group};
  node.flops = n;
  g.add_node(std::move(node));
  return y;
}

}  // namespace waft::ops
