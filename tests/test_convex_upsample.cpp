// kernels/convex_upsample.cl (both variants) against a plain-loop reference in double.
#include <algorithm>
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
      {2, 3, 17, 1, 2.f, 8.f, 100.f},   // 1 channel, 2 images, a row past one work-group
      {1, 6, 5, 41, 1.f, 8.f, 20.f},    // logits
      {1, 3, 9, 41, 1.f, 400.f, 20.f},  // mask logits up to +-100 after scaling
      {1, 16, 24, 41, 1.f, 8.f, 20.f},  // one moderately sized case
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
