// kernels/conv_transpose.cl (both variants) against plain loops over PyTorch's ConvTranspose2d
// weight layout [cin, cout, k, k], in double.
#include <array>
#include <cmath>

#include "host/ops/conv_transpose.hpp"
#include "tests/harness.hpp"

using namespace waft;

namespace {

struct Case {
  int n, h, w, cin, cout, k;
  bool bias = true;
  ops::Act act = ops::Act::None;
};

// x is NHWC [n, h, w, ldx] read at channels [x_off, x_off + cin). Returns [n, h*k, w*k, cout]
// without bias or activation.
std::vector<double> convt_ref(const std::vector<float>& x, int n, int h, int w, int ldx, int x_off,
                              const std::vector<float>& wt, int cin, int cout, int k) {
  const int ho = h * k, wo = w * k;
  std::vector<double> y(size_t(n) * ho * wo * cout, 0.0);
  for (int b = 0; b < n; ++b)
    for (int iy = 0; iy < h; ++iy)
      for (int ix = 0; ix < w; ++ix) {
        const float* px = &x[((size_t(b) * h + iy) * w + ix) * ldx + x_off];
        for (int a = 0; a < k; ++a)
          for (int c = 0; c < k; ++c)
            for (int o = 0; o < cout; ++o) {
              double acc = 0;
              for (int i = 0; i < cin; ++i)
                acc += double(px[i]) * wt[((size_t(i) * cout + o) * k + a) * k + c];
              y[((size_t(b) * ho + iy * k + a) * wo + ix * k + c) * cout + o] = acc;
            }
      }
  return y;
}

// float32 accumulation over cin products of size ~1.
double tolerance(int cin) {
  return 8e-6 * std::sqrt(double(cin));
}

// small_tiles: the 32x32 tiles (64 work-items) of devices with small work-groups. px, width: the
// CPU blocking forced (test::force_conv_blocking; zeros: the device's).
Graph make_graph(KernelStyle style, bool small_tiles = false, std::array<int, 3> px = {0, 0, 0},
                 int width = 0) {
  Graph g(test::device(), test::graph_options());
  Tuning t = g.tuning();
  t.conv = style;
  if (small_tiles) t.gemm_tm = t.gemm_tn = 32;
  test::force_conv_blocking(t, px, width);
  g.set_tuning(t);
  return g;
}

void run_case(const Case& c, KernelStyle style, bool small_tiles = false,
              std::array<int, 3> px = {0, 0, 0}, int width = 0) {
  if (test::skip_large(double(c.n) * c.h * c.w * c.cin * c.cout * c.k * c.k,
                       std::string("conv_transpose ") + style_name(style) + " " +
                           std::to_string(c.cin) + "->" + std::to_string(c.cout) + " k" +
                           std::to_string(c.k),
                       style == KernelStyle::Tiled))
    return;
  Graph g = make_graph(style, small_tiles, px, width);
  const auto xv = test::random_vector(size_t(c.n) * c.h * c.w * c.cin, 51);
  const auto wv = test::random_vector(size_t(c.cin) * c.cout * c.k * c.k, 52);
  const auto bv = test::random_vector(c.cout, 53);
  const TensorId x = g.input("x", Shape{c.n, c.h, c.w, c.cin});
  const auto w = ops::upload_conv_transpose(g, "up", wv, c.bias ? bv : std::vector<float>{}, c.cin,
                                            c.cout, c.k);
  const TensorId y = ops::conv_transpose(g, "up", x, w, c.act);
  g.mark_output(y);
  test::run_graph(g, {{x, xv}});
  const auto acc = convt_ref(xv, c.n, c.h, c.w, c.cin, 0, wv, c.cin, c.cout, c.k);
  std::vector<float> ref(acc.size());
  for (size_t i = 0; i < acc.size(); ++i) {
    double v = acc[i] + (c.bias ? bv[i % c.cout] : 0.0);
    if (c.act == ops::Act::Gelu) v = 0.5 * v * (1 + std::erf(v / std::sqrt(2.0)));
    ref[i] = float(v);
  }
  const std::string label = std::string("conv_transpose ") + style_name(style) +
                            (small_tiles ? "32" : "") + test::conv_blocking_label(px, width) +
                            " n" + std::to_string(c.n) + " " + std::to_string(c.h) + "x" +
                            std::to_string(c.w) + " " + std::to_string(c.cin) + "->" +
                            std::to_string(c.cout) + " k" + std::to_string(c.k) +
                            (c.bias ? " bias" : "") + (c.act != ops::Act::None ? " gelu" : "");
  test::check_close(g.read(y), ref, tolerance(c.cin), 1e-5, label);
}

}  // namespace

TEST_CASE("conv_transpose: k = stride 8, 4, 2 and awkward sizes, both variants") {
  const Case cases[] = {
      {1, 3, 5, 384, 48, 8},        // DPT level 0 (ViT-S)
      {1, 3, 5, 384, 96, 4},        // level 1
      {1, 3, 5, 384, 192, 2},       // level 2
      {2, 3, 5, 7, 5, 2},           // awkward channels, batch 2
      {2, 4, 3, 41, 36, 4, false},  // channel tails on both sides, no bias
      {1, 1, 1, 1, 1, 8},          {2, 5, 7, 16, 20, 2, true, ops::Act::Gelu},
  };
  for (KernelStyle s : {KernelStyle::CPU, KernelStyle::Tiled})
    for (const Case& c : cases) run_case(c, s);
}

TEST_CASE("conv_transpose: every CPU blocking (1, 2, 3 channel vectors x 2, 3, 4, 6, 8 pixels)") {
  // Width 16: 16, 32 and 48 output channels select 1, 2 and 3 vectors; width 8: one vector for
  // all. 3 x 5 = 15 input pixels leave a tail for every pixel count but 3.
  const Case cases[] = {{1, 3, 5, 12, 16, 2}, {1, 3, 5, 20, 32, 2, false}, {1, 3, 5, 9, 48, 4}};
  for (int width : {8, 16})
    for (const std::array<int, 3> px :
         {std::array<int, 3>{8, 4, 2}, std::array<int, 3>{6, 3, 3}, std::array<int, 3>{4, 2, 6},
          std::array<int, 3>{2, 8, 8}, std::array<int, 3>{3, 6, 4}})
      for (const Case& c : cases) run_case(c, KernelStyle::CPU, false, px, width);
}

TEST_CASE("conv_transpose: reads and writes channel slices") {
  // out[..., 4:4+cout] = convT(x[..., 2:2+cin]); the other channels keep their values.
  for (KernelStyle s : {KernelStyle::CPU, KernelStyle::Tiled}) {
    Graph g = make_graph(s);
    const int n = 2, h = 3, w = 4, cx = 30, cin = 24, cout = 10, co = 17, k = 2;
    const auto xv = test::random_vector(size_t(n) * h * w * cx, 61);
    const auto wv = test::random_vector(size_t(cin) * cout * k * k, 62);
    const auto bv = test::random_vector(cout, 63);
    const auto ov = test::random_vector(size_t(n) * h * k * w * k * co, 64);
    const TensorId x = g.input("x", Shape{n, h, w, cx});
    const TensorId out = g.input("out", Shape{n, h * k, w * k, co});
    g.mark_output(out);
    const auto tw = ops::upload_conv_transpose(g, "up", wv, bv, cin, cout, k);
    ops::conv_transpose_into(g, "up", x, 2, tw, out, 4);
    test::run_graph(g, {{x, xv}, {out, ov}});
    const auto acc = convt_ref(xv, n, h, w, cx, 2, wv, cin, cout, k);
    std::vector<float> ref = ov;
    for (size_t p = 0; p < size_t(n) * h * k * w * k; ++p)
      for (int o = 0; o < cout; ++o) ref[p * co + 4 + o] = float(acc[p * cout + o] + bv[o]);
    test::check_close(g.read(out), ref, tolerance(cin), 1e-5,
                      std::string("conv_transpose slice ") + style_name(s));
  }
}

TEST_CASE("conv_transpose: shape errors are reported") {
  Graph g(test::device(), test::graph_options());
  const TensorId x = g.input("x", Shape{1, 3, 3, 8});
  const auto w =
      ops::upload_conv_transpose(g, "up", test::random_vector(8 * 4 * 4, 1), {}, 8, 4, 2);
  const TensorId bad = g.tensor("bad", Shape{1, 6, 5, 4});
  CHECK_THROWS_AS(ops::conv_transpose_into(g, "up", x, 0, w, bad, 0), Error);
  const TensorId narrow = g.tensor("narrow", Shape{1, 6, 6, 3});
  CHECK_THROWS_AS(ops::conv_transpose_into(g, "up", x, 0, w, narrow, 0), Error);
}

TEST_CASE("conv_transpose: tiled variant with 32x32 tiles") {
  run_case({2, 3, 5, 40, 20, 4}, KernelStyle::Tiled, true);
}
