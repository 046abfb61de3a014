#include "host/ops/layernorm.hpp"

#include "host/program_cache.hpp"

namespace waft::ops {

namespace {
// Rows per work-group: a fixed local size (PoCL compiles one work-group function per size).
constexpr size_t kRowsPerGroup = 8;
}  // namespace

LayerNormWeights upload_layer_norm(Graph& g, const std::string& name,
                                   const std::vector<float>& weight,
                                   const std::vector<float>& bias) {
  require(
      !weight.empty() && weight.size() == bias.size(), "layer_norm", name,
      std::to_string(weight.size()) + " weights but " + std::to_string(bias.size()) + " biases");
  LayerNormWeights w;
  w.c = static_cast<int>(weight.size());
  w.weight = g.constant(name + ".weight", Shape{1, 1, 1, w.c}, weight);
  w.bias = g.constant(name + ".bias", Shape{1, 1, 1, w.c}, bias);
  return w;
}

TensorId layer_norm(Graph& g, const std::string& name, TensorId x, const LayerNormWeights& w,
                    float eps) {
  const Shape s = g.shape(x);
  require(s.c == w.c, "layer_norm", name,
          "input " + s.str() + " has " + std::to_string(s.c) + " channels, weights have " +
              std::to_string(w.c));
  require(eps > 0, "layer_norm", name, "eps must be positive");
  const TensorId y = g.tensor(name, s);
  const int rows = static_cast<int>(s.pixels());
  NodeDesc node;
  node.name = name;
  node.family = "layernorm";
  node.kernel = "layernorm_rows";
  node.options = wide_loads_option(g.device().info());  // host/program_cache.hpp
  node.args = {Arg::in(x),         Arg::in(w.weight), Arg::in(w.bias), Arg::out(y),
               Arg::integer(rows), Arg::integer(s.c), Arg::real(eps)};
  node.global = {round_up(rows, kRowsPerGroup)};
  node.local = {kRowsPerGroup};
  node.flops = 8.0 * s.numel();  // sum, centre, square, centre again, scale, affine
  g.add_node(std::move(node));
  return y;
}

}  // namespace waft::ops
