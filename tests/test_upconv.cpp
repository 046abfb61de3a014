// kernels/upconv.cl against the two convolutions it replaces, in double: PyTorch's
// ConvTranspose2d (kernel = stride = s, weight [cin, mid, s, s], bias) and then Conv2d 3x3 with
// zero padding 1 and no bias (weight [cout, mid, 3, 3]).
#include <algorithm>
#include <cmath>

#include "host/ops/upconv.hpp"
#include "tests/harness.hpp"

using namespace waft;

namespace {

struct Case {
  int n, h, w, cin, mid, cout, s;
  bool bias = true;
};

std::vector<double> upconv_ref(const Case& k, const std::vector<float>& u,
                               const std::vector<float>& wt, const std::vector<float>& bt,
                               const std::vector<float>& w3) {
  const int H = k.h * k.s, W = k.w * k.s;
  std::vector<double> U(size_t(k.n) * H * W * k.mid);
  for (int b = 0; b < k.n; ++b)
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const float* t = &u[((size_t(b) * k.h + y / k.s) * k.w + x / k.s) * k.cin];
        const int a = y % k.s, c = x % k.s;
        for (int o = 0; o < k.mid; ++o) {
          double acc = k.bias ? bt[o] : 0.0;
          for (int i = 0; i < k.cin; ++i)
            acc += double(t[i]) * wt[((size_t(i) * k.mid + o) * k.s + a) * k.s + c];
          U[((size_t(b) * H + y) * W + x) * k.mid + o] = acc;
        }
      }
  std::vector<double> A(size_t(k.n) * H * W * k.cout, 0.0);
  for (int b = 0; b < k.n; ++b)
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x)
        for (int f = 0; f < k.cout; ++f) {
          double acc = 0;
          for (int dy = -1; dy <= 1; ++dy)
            for (int dx = -1; dx <= 1; ++dx) {
              const int yy = y + dy, xx = x + dx;
              if (yy < 0 || yy >= H || xx < 0 || xx >= W) continue;
              const double* p = &U[((size_t(b) * H + yy) * W + xx) * k.mid];
              for (int o = 0; o < k.mid; ++o)
                acc += p[o] * w3[((size_t(f) * k.mid + o) * 3 + dy + 1) * 3 + dx + 1];
            }
          A[((size_t(b) * H + y) * W + x) * k.cout + f] = acc;
        }
  return A;
}

}  // namespace

TEST_CASE("upconv3x3: transposed conv (k = s) then 3x3 conv, as one map, against the two") {
  const Case cases[] = {
      {1, 1, 1, 8, 8, 8, 8},            // one token: every neighbour outside is padding
      {1, 4, 7, 48, 48, 48, 8},         // the DPT's level 0 (ViT-S widths), a partial token block
      {2, 3, 5, 12, 12, 20, 4},         // two images, cout past a multiple of 16
      {1, 5, 13, 24, 16, 33, 2},        // s = 2: every sub-position a corner; cin != mid
      {1, 2, 9, 32, 32, 16, 4, false},  // no bias
      {1, 3, 3, 96, 96, 48, 4},         // level 1's widths
  };
  // Rows of tokens a work-item: the device's, and the other register file's (RM 6 or 8), by
  // the native float width the launcher reads.
  for (int width : {8, 16})
    for (const Case& k : cases) {
      Graph g(test::device(), test::graph_options());
      Tuning t = g.tuning();
      t.conv = KernelStyle::CPU;
      t.native_float_width = width;
      g.set_tuning(t);
      const unsigned seed = 40 + k.s + k.cin;
      const auto u = test::random_vector(size_t(k.n) * k.h * k.w * k.cin, seed);
      const auto wt = test::random_vector(size_t(k.cin) * k.mid * k.s * k.s, seed + 1, -0.5f, 0.5f);
      const auto bt = test::random_vector(size_t(k.mid), seed + 2);
      const auto w3 = test::random_vector(size_t(k.cout) * k.mid * 9, seed + 3, -0.5f, 0.5f);
      const TensorId x = g.input("u", Shape{k.n, k.h, k.w, k.cin});
      const auto w = ops::upload_upconv3x3(g, "up", wt, k.bias ? bt : std::vector<float>{}, w3,
                                           k.cin, k.mid, k.cout, k.s);
      const TensorId y = ops::upconv3x3(g, "up", x, w);
      g.mark_output(y);
      test::run_graph(g, {{x, u}});
      const std::vector<double> ref = upconv_ref(k, u, wt, bt, w3);
      std::vector<float> want(ref.begin(), ref.end());
      double peak = 0;
      for (double v : ref) peak = std::max(peak, std::fabs(v));
      // float32 sums of up to 4 cin products (E rounded once from double): a few ulps of the
      // largest output times sqrt(cin).
      const double atol = 2.5e-7 * std::sqrt(double(k.cin)) * peak;
      test::check_close(g.read(y), want, atol, 0,
                        "upconv3x3 s=" + std::to_string(k.s) + " [" + std::to_string(k.n) + "," +
                            std::to_string(k.h) + "," + std::to_string(k.w) + "," +
                            std::to_string(k.cin) + "->" + std::to_string(k.mid) + "->" +
                            std::to_string(k.cout) + "] width " + std::to_string(width));
    }
}

TEST_CASE("upconv3x3: sub-position offsets, bad sizes and GPU-style graphs are refused") {
  CHECK(ops::upconv_offsets(0, 8) == std::vector<int>{-1, 0});
  CHECK(ops::upconv_offsets(3, 8) == std::vector<int>{0});
  CHECK(ops::upconv_offsets(7, 8) == std::vector<int>{0, 1});
  CHECK(ops::upconv_offsets(1, 2) == std::vector<int>{0, 1});
  std::vector<float> e, b;
  CHECK_THROWS_WITH_AS(
      ops::compose_upconv3x3(std::vector<float>(10), {}, std::vector<float>(9), 1, 1, 1, 2, e, b),
      doctest::Contains("compose_upconv3x3"), Error);
  Graph g(test::device(), test::graph_options());
  Tuning t = g.tuning();
  t.conv = KernelStyle::Tiled;
  g.set_tuning(t);
  const TensorId x = g.input("u", Shape{1, 2, 2, 4});
  const auto w = ops::upload_upconv3x3(g, "up", test::random_vector(4 * 4 * 4, 1), {},
                                       test::random_vector(4 * 4 * 9, 2), 4, 4, 4, 2);
  CHECK_THROWS_WITH_AS(ops::upconv3x3(g, "up", x, w), doctest::Contains("CPU-style only"), Error);
  CHECK_THROWS_WITH_AS(ops::upload_upconv3x3(g, "bad", {}, {}, {}, 4, 4, 4, 1),
                       doctest::Contains("s=1"), Error);
}
