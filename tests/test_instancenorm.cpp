// kernels/instancenorm.cl against a double-precision two-pass reference.
#include <cmath>

#include "host/ops/instancenorm.hpp"
#include "tests/harness.hpp"

using namespace waft;

namespace {

// Channel c of every sample: c % 3 == 0 spread 2 around 0; c % 3 == 1 around 3.0 with a variance
// of about 2e-5 (the size of eps, as in the network's first VitIter InstanceNorm); c % 3 == 2
// around 3.0 with noise 1e-3 (variance 3e-7, far below eps).
std::vector<float> make_input(const Shape& s, unsigned seed) {
  auto v = test::random_vector(s.numel(), seed);
  for (size_t i = 0; i < v.size(); ++i) {
    const int c = int(i % s.c);
    if (c % 3 == 0)
      v[i] *= 2.f;
    else if (c % 3 == 1)
      v[i] = 3.f + 7.7e-3f * v[i];
    else
      v[i] = 3.f + 1e-3f * v[i];
  }
  test::round_to_storage(v);
  return v;
}

struct Ref {
  std::vector<double> mean, rstd;  // [n, c]
  std::vector<float> y;
};

Ref instance_norm_ref(const std::vector<float>& x, const Shape& s, double eps, bool silu) {
  const int HW = s.h * s.w, C = s.c;
  Ref r;
  r.mean.assign(size_t(s.n) * C, 0);
  r.rstd.assign(size_t(s.n) * C, 0);
  r.y.resize(x.size());
  for (int n = 0; n < s.n; ++n)
    for (int c = 0; c < C; ++c) {
      auto at = [&](int p) { return size_t(n * HW + p) * C + c; };
      double mean = 0, var = 0;
      for (int p = 0; p < HW; ++p) mean += x[at(p)];
      mean /= HW;
      for (int p = 0; p < HW; ++p) var += (x[at(p)] - mean) * (x[at(p)] - mean);
      var /= HW;
      const double rstd = 1 / std::sqrt(var + eps);
      r.mean[size_t(n) * C + c] = mean;
      r.rstd[size_t(n) * C + c] = rstd;
      for (int p = 0; p < HW; ++p) {
        double v = (x[at(p)] - mean) * rstd;
        if (silu) v = v / (1 + std::exp(-v));
        r.y[at(p)] = float(v);
      }
    }
  return r;
}

void run_case(const Shape& s, bool silu, unsigned seed) {
  Graph g(test::device(), test::graph_options());
  const TensorId x = g.input("x", s);
  const TensorId st = ops::instance_norm_stats(g, "in", x, 1e-5f);
  const TensorId y =
      ops::instance_norm_apply(g, "in", x, st, silu ? ops::Act::Silu : ops::Act::None);
  g.mark_output(st);
  g.mark_output(y);
  const auto xv = make_input(s, seed);
  test::run_graph(g, {{x, xv}});
  const Ref r = instance_norm_ref(xv, s, 1e-5, silu);

  const auto stats = g.read(st);
  std::vector<float> gm, gr, wm, wr;
  for (int n = 0; n < s.n; ++n)
    for (int c = 0; c < s.c; ++c) {
      gm.push_back(stats[size_t(n) * 2 * s.c + c]);
      gr.push_back(stats[size_t(n) * 2 * s.c + s.c + c]);
      wm.push_back(float(r.mean[size_t(n) * s.c + c]));
      wr.push_back(float(r.rstd[size_t(n) * s.c + c]));
    }
  const std::string tag = " " + s.str() + (silu ? " silu" : "");
  // The mean is one float32: within an ulp or two of the exact one (3.0 has ulp 2.4e-7).
  test::check_close(gm, wm, 1e-6, 1e-6, "instnorm mean" + tag);
  // rstd (up to 316 here) is where a poor variance shows; two passes keep it to a few ulps.
  test::check_close(gr, wr, 0, 1e-5, "instnorm rstd" + tag);
  // Outputs (x - mean) * rstd: the rounding of the float32 mean (<= 1.2e-7 around 3.0), times
  // rstd (<= 316), bounds the absolute error near 4e-5 in the tiny-variance channels.
  test::check_close(g.read(y), r.y, 8e-5, 1e-5, "instnorm out" + tag);
}

}  // namespace

TEST_CASE("instancenorm: shapes, tiny variances, SiLU on and off") {
  auto run_case = [](const Shape& s, bool silu, unsigned seed) {
    if (!test::skip_large(double(s.numel()), "instancenorm " + s.str())) ::run_case(s, silu, seed);
  };
  unsigned seed = 300;
  for (bool silu : {false, true}) {
    run_case(Shape{2, 13, 17, 48}, silu, seed++);  // one block, 3 chunks
    run_case(Shape{1, 1, 1, 3}, silu, seed++);     // H*W = 1: variance 0, output 0
    run_case(Shape{2, 23, 29, 41}, silu, seed++);  // 3 blocks, last one short, channel tail
    run_case(Shape{1, 64, 96, 96}, silu, seed++);  // 24 blocks; 6 chunks, one at a time
    run_case(Shape{1, 20, 30, 64}, silu, seed++);  // 3 blocks; 4 chunks, the most streamed
  }
  run_case(Shape{1, 16, 16, 5}, false, seed++);    // exactly one block, channels < 16
  run_case(Shape{1, 272, 480, 48}, true, seed++);  // the network's largest map: 510 blocks
}

TEST_CASE("instancenorm: statistics shape errors are reported") {
  Graph g(test::device(), test::graph_options());
  const TensorId x = g.input("x", Shape{1, 4, 4, 8});
  const TensorId z = g.input("z", Shape{1, 4, 4, 6});
  const TensorId st = ops::instance_norm_stats(g, "in", z, 1e-5f);
  CHECK_THROWS_WITH_AS(ops::instance_norm_apply(g, "in", x, st), doctest::Contains("statistics"),
                       Error);
}
