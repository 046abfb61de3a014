// kernels/convex_upsample.cl (both variants) against a plain-loop reference in double.
#include <algorithm>
#include <array>
#include <cmath>

#include "host/ops/convex_upsample.hpp"
#include "tests/harness.hpp"

using namespace waft;

namespace {

void set_style(Graph& g, KernelStyle s) {
  Tuning t = g.tuning();
  t.conv = s;
  g.set_tuning(t);
}

// out[n, 2y+a, 2x+b, off + c] for c < C, reading x channels [xo, xo + C) (x_ld per pixel) and
// mask channels [mo, mo + 36) (m_ld per pixel); out has o_ld channels.
void convex_ref(const std::vector<float>& x, int xo, int x_ld, int C, const std::vector<float>& m,
                int mo, int m_ld, int N, int H, int W, double scale, double mult,
                std::vector<float>& out, int off, int o_ld) {
  for (int n = 0; n < N; ++n)
    for (int y = 0; y < H; ++y)
      for (int xx = 0; xx < W; ++xx) {
        const size_t p = (size_t(n) * H + y) * W + xx;
        for (int a = 0; a < 2; ++a)
          for (int b = 0; b < 2; ++b) {
            double logit[9], mx = -INFINITY, sum = 0;
            for (int k = 0; k < 9; ++k) {
              logit[k] = scale * m[p * m_ld + mo + 4 * k + 2 * a + b];
              mx = std::max(mx, logit[k]);
            }
            for (int k = 0; k < 9; ++k) sum += logit[k] = std::exp(logit[k] - mx);
            const size_t q = (size_t(n) * 2 * H + 2 * y + a) * 2 * W + 2 * xx + b;
            for (int c = 0; c < C; ++c) {
              double acc = 0;
              for (int k = 0; k < 9; ++k) {
                const int sy = y + k / 3 - 1, sx = xx + k % 3 - 1;
                if (sy < 0 || sy >= H || sx < 0 || sx >= W) continue;  // zero padding
                acc += logit[k] / sum * x[((size_t(n) * H + sy) * W + sx) * x_ld + xo + c];
              }
              out[q * o_ld + off + c] = float(mult * acc);
            }
          }
      }
}

}  // namespace

TEST_CASE("convex_upsample: C in {1, 4, 41}, borders, both variants") {
  struct Case {
    int n, h, w, c;
    float mult;
    float mask_range;  // mask values in [-r, r) before the 0.25 scale
    float x_range;     // x values in [0, r) (disparity-like) or [-r, r) for logits/info
  };
  const Case cases[] = {
      {1, 1, 1, 1, 2.f, 8.f, 100.f},    // every neighbour but the centre is padding
      {1, 5, 7, 1, 2.f, 8.f, 100.f},    // 2 * disp
      {2, 4, 3, 4, 1.f, 8.f, 3.f},      // info
      {2, 5, 9, 4, 1.f, 8.f, 3.f},      // info: two full runs of 4 pixels a row, and a tail
      {2, 3, 17, 1, 2.f, 8.f, 100.f},   // 1 channel, 2 images, a row past one work-group
      {1, 6, 5, 41, 1.f, 8.f, 20.f},    // logits
      {1, 3, 9, 41, 1.f, 400.f, 20.f},  // mask logits up to +-100 after scaling
      {1, 16, 24, 41, 1.f, 8.f, 20.f},  // one moderately sized case
      {1, 4, 6, 41, 2.f, 8.f, 20.f},    // mult 2 on the 16- and 4-channel chunks too
      {1, 3, 5, 7, 3.f, 8.f, 10.f},     // a 4-channel chunk and 3 single channels, mult 3
      {1, 2, 9, 16, 1.f, 8.f, 3.f},     // exactly one 16-channel chunk
      {1, 2, 3, 19, 1.f, 8.f, 3.f},     // a 16-channel chunk and 3 single channels
  };
  for (KernelStyle st : {KernelStyle::CPU, KernelStyle::Tiled})
    for (const Case& k : cases) {
      Graph g(test::device(), test::graph_options());
      set_style(g, st);
      const TensorId x = g.input("x", Shape{k.n, k.h, k.w, k.c});
      const TensorId m = g.input("mask", Shape{k.n, k.h, k.w, 36});
      ops::ConvexUpsample p;
      p.multiplier = k.mult;
      const TensorId y = ops::convex_upsample(g, "up", x, m, p);
      g.mark_output(y);
      const bool signed_x = k.mult == 1.f;
      const auto xv = test::random_vector(size_t(k.n) * k.h * k.w * k.c, 71,
                                          signed_x ? -k.x_range : 0.f, k.x_range);
      const auto mv =
          test::random_vector(size_t(k.n) * k.h * k.w * 36, 72, -k.mask_range, k.mask_range);
      test::run_graph(g, {{x, xv}, {m, mv}});
      std::vector<float> ref(size_t(k.n) * 4 * k.h * k.w * k.c);
      convex_ref(xv, 0, k.c, k.c, mv, 0, 36, k.n, k.h, k.w, 0.25, k.mult, ref, 0, k.c);
      // Nine float products of weights (relative error ~1e-6) with values up to mult * x_range.
      const double atol = 1e-6 * k.mult * k.x_range;
      test::check_close(g.read(y), ref, atol, 1e-6,
                        std::string("convex_upsample ") + style_name(st) + " [" +
                            std::to_string(k.n) + "," + std::to_string(k.h) + "," +
                            std::to_string(k.w) + "," + std::to_string(k.c) + "] mult " +
                            std::to_string(int(k.mult)) + " mask +-" +
                            std::to_string(int(k.mask_range)));
    }
}

TEST_CASE("convex_upsample: channel ranges of fused tensors, into a channel offset") {
  // x = channels [1, 5) of a 6-channel tensor, the mask = channels [5, 41) of a 41-channel head
  // output, written into channels [2, 6) of a 9-channel output (the rest keeps its values).
  for (KernelStyle st : {KernelStyle::CPU, KernelStyle::Tiled}) {
    Graph g(test::device(), test::graph_options());
    set_style(g, st);
    const int N = 2, H = 5, W = 6;
    const TensorId x = g.input("x", Shape{N, H, W, 6});
    const TensorId m = g.input("head", Shape{N, H, W, 41});
    const TensorId out = g.input("out", Shape{N, 2 * H, 2 * W, 9});
    g.mark_output(out);
    ops::convex_upsample_into(g, "up", x, {1, 4}, m, 5, out, 2, {0.25f, 1.f});
    const auto xv = test::random_vector(size_t(N) * H * W * 6, 73);
    const auto mv = test::random_vector(size_t(N) * H * W * 41, 74, -8.f, 8.f);
    auto ref = test::random_vector(size_t(N) * 4 * H * W * 9, 75);
    test::run_graph(g, {{x, xv}, {m, mv}, {out, ref}});
    convex_ref(xv, 1, 6, 4, mv, 5, 41, N, H, W, 0.25, 1.0, ref, 2, 9);
    test::check_close(g.read(out), ref, 1e-6, 1e-6,
                      std::string("convex_upsample slices ") + style_name(st));
  }
}

TEST_CASE("convex_upsample: one channel of a fused tensor into a strided output, short rows") {
  // convex_upsample_cpu's 1-channel blend across a run of four pixels with x_ld > 1, a channel
  // offset and an output of 3 channels (the per-output stores), at widths of whole runs, runs
  // and a tail of 1 or 2, and one row.
  for (KernelStyle st : {KernelStyle::CPU, KernelStyle::Tiled})
    for (const auto& [H, W] : {std::array<int, 2>{1, 9}, {3, 6}, {2, 8}, {4, 2}}) {
      Graph g(test::device(), test::graph_options());
      set_style(g, st);
      const int N = 2;
      const TensorId x = g.input("x", Shape{N, H, W, 5});
      const TensorId m = g.input("mask", Shape{N, H, W, 36});
      const TensorId out = g.input("out", Shape{N, 2 * H, 2 * W, 3});
      g.mark_output(out);
      ops::convex_upsample_into(g, "up", x, {2, 1}, m, 0, out, 1, {0.25f, 2.f});
      const auto xv = test::random_vector(size_t(N) * H * W * 5, 76, 0.f, 100.f);
      const auto mv = test::random_vector(size_t(N) * H * W * 36, 77, -8.f, 8.f);
      auto ref = test::random_vector(size_t(N) * 4 * H * W * 3, 78);
      test::run_graph(g, {{x, xv}, {m, mv}, {out, ref}});
      convex_ref(xv, 2, 5, 1, mv, 0, 36, N, H, W, 0.25, 2.0, ref, 1, 3);
      test::check_close(g.read(out), ref, 2e-4, 1e-6,
                        std::string("convex_upsample 1 channel strided ") + style_name(st) + " " +
                            std::to_string(H) + "x" + std::to_string(W));
    }
}

TEST_CASE(
    "convex_upsample_shared: two targets with one mask (the iterations' disparity and info)") {
  // Target 0: 1 channel times 2 into its own tensor; target 1: channels [1, 5) of a 6-channel
  // tensor into channels [3, 7) of a 9-channel output whose other channels keep their values.
  // Both styles (CPU: one PAIR launch; GPU style: one launch per target), borders included.
  for (KernelStyle st : {KernelStyle::CPU, KernelStyle::Tiled})
    for (const auto& [N, H, W] : {std::array<int, 3>{1, 1, 1}, {2, 5, 7}, {1, 9, 19}}) {
      Graph g(test::device(), test::graph_options());
      set_style(g, st);
      const TensorId d = g.input("d", Shape{N, H, W, 1});
      const TensorId info = g.input("info", Shape{N, H, W, 6});
      const TensorId m = g.input("mask", Shape{N, H, W, 40});
      const TensorId d_up = g.tensor("d_up", Shape{N, 2 * H, 2 * W, 1});
      const TensorId info_up = g.input("info_up", Shape{N, 2 * H, 2 * W, 9});
      g.mark_output(d_up);
      g.mark_output(info_up);
      ops::convex_upsample_shared(g, "up", m, 4, 0.25f,
                                  {{d, {}, d_up, 0, 2.f}, {info, {1, 4}, info_up, 3, 1.f}});
      CHECK(g.nodes().size() == (st == KernelStyle::CPU ? 1u : 2u));
      const auto dv = test::random_vector(size_t(N) * H * W, 81, 0.f, 100.f);
      const auto iv = test::random_vector(size_t(N) * H * W * 6, 82, -3.f, 3.f);
      const auto mv = test::random_vector(size_t(N) * H * W * 40, 83, -8.f, 8.f);
      auto info_ref = test::random_vector(size_t(N) * 4 * H * W * 9, 84);
      test::run_graph(g, {{d, dv}, {info, iv}, {m, mv}, {info_up, info_ref}});
      std::vector<float> d_ref(size_t(N) * 4 * H * W);
      convex_ref(dv, 0, 1, 1, mv, 4, 40, N, H, W, 0.25, 2.0, d_ref, 0, 1);
      convex_ref(iv, 1, 6, 4, mv, 4, 40, N, H, W, 0.25, 1.0, info_ref, 3, 9);
      const std::string what = std::string("convex_upsample_shared ") + style_name(st) + " " +
                               std::to_string(N) + "x" + std::to_string(H) + "x" +
                               std::to_string(W);
      test::check_close(g.read(d_up), d_ref, 1e-6 * 2 * 100, 1e-6, what + " disparity");
      test::check_close(g.read(info_up), info_ref, 1e-6 * 3, 1e-6, what + " info");
    }
}

TEST_CASE("convex_upsample_shared: refuses overlapping outputs and more than two targets") {
  Graph g(test::device(), test::graph_options());
  const TensorId a = g.input("a", Shape{1, 3, 4, 2});
  const TensorId m = g.input("mask", Shape{1, 3, 4, 36});
  const TensorId out = g.tensor("out", Shape{1, 6, 8, 3});
  CHECK_THROWS_WITH_AS(ops::convex_upsample_shared(g, "up", m, 0, 0.25f,
                                                   {{a, {}, out, 0, 1.f}, {a, {}, out, 1, 1.f}}),
                       doctest::Contains("the two targets write the same output channels"), Error);
  CHECK_THROWS_WITH_AS(
      ops::convex_upsample_shared(
          g, "up", m, 0, 0.25f,
          {{a, {0, 1}, out, 0, 1.f}, {a, {0, 1}, out, 1, 1.f}, {a, {0, 1}, out, 2, 1.f}}),
      doctest::Contains("one or two targets"), Error);
  CHECK_THROWS_WITH_AS(ops::convex_upsample_shared(
                           g, "up", m, 0, 0.25f, {{a, {}, out, 0, 1.f}, {out, {0, 1}, a, 0, 1.f}}),
                       doctest::Contains("in place"), Error);
  CHECK(g.nodes().empty());
}
