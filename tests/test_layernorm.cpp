// kernels/layernorm.cl against a double-precision two-pass reference.
#include <cmath>

#include "host/ops/layernorm.hpp"
#include "tests/harness.hpp"

using namespace waft;

namespace {

std::vector<float> layer_norm_ref(const std::vector<float>& x, const std::vector<float>& w,
                                  const std::vector<float>& b, int rows, int c, double eps) {
  std::vector<float> y(x.size());
  for (int r = 0; r < rows; ++r) {
    const float* xr = &x[size_t(r) * c];
    double mean = 0, var = 0;
    for (int i = 0; i < c; ++i) mean += xr[i];
    mean /= c;
    for (int i = 0; i < c; ++i) var += (xr[i] - mean) * (xr[i] - mean);
    var /= c;
    const double rstd = 1 / std::sqrt(var + eps);
    for (int i = 0; i < c; ++i) y[size_t(r) * c + i] = float((xr[i] - mean) * rstd * w[i] + b[i]);
  }
  return y;
}

void run_case(int n, int t, int c, float offset, float spread, unsigned seed) {
  Graph g(test::device(), test::graph_options());
  const Shape s{n, 1, t, c};
  auto xv = test::random_vector(s.numel(), seed, -spread, spread);
  for (float& v : xv) v += offset;
  test::round_to_storage(xv);
  const auto wv = test::random_vector(c, seed + 1, 0.5f, 1.5f);
  const auto bv = test::random_vector(c, seed + 2);
  const TensorId x = g.input("x", s);
  const auto w = ops::upload_layer_norm(g, "ln", wv, bv);
  const TensorId y = ops::layer_norm(g, "ln", x, w, 1e-6f);
  g.mark_output(y);
  test::run_graph(g, {{x, xv}});
  const auto ref = layer_norm_ref(xv, wv, bv, int(s.pixels()), c, 1e-6);
  // Outputs are O(1). The corrected two-pass variance keeps the error at a few float32 ulps of
  // the output even for a mean 1000x the spread; a one-pass E[x^2] - E[x]^2 would fail this.
  test::check_close(g.read(y), ref, 3e-6, 2e-6,
                    "layernorm " + s.str() + " offset " + std::to_string(int(offset)));
}

}  // namespace

TEST_CASE("layernorm: channel counts, token counts, zero-mean data") {
  unsigned seed = 100;
  for (int c : {1, 5, 48, 384, 1000})
    for (int t : {1, 7, 130}) run_case(1, t, c, 0.f, 2.f, seed++);
  run_case(2, 33, 96, 0.f, 1.f, seed++);
}

TEST_CASE("layernorm: large mean, small spread (variance accuracy)") {
  unsigned seed = 200;
  for (int c : {1, 5, 48, 384, 1000})
    for (int t : {1, 7, 130}) run_case(1, t, c, 100.f, 0.1f, seed++);
}

TEST_CASE("layernorm: shape errors are reported") {
  Graph g(test::device(), test::graph_options());
  const TensorId x = g.input("x", Shape{1, 1, 4, 8});
  const auto w =
      ops::upload_layer_norm(g, "ln", std::vector<float>(6, 1.f), std::vector<float>(6, 0.f));
  CHECK_THROWS_WITH_AS(ops::layer_norm(g, "ln", x, w, 1e-6f), doctest::Contains("6"), Error);
}
