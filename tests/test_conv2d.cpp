// kernels/conv2d.cl (both variants) against plain loops over PyTorch's weight layout, in double.
#include <array>
#include <cmath>

#include "host/ops/conv2d.hpp"
#include "tests/harness.hpp"

using namespace waft;

namespace {

struct Case {
  int n, h, w, cin, cout, k, stride, pad;
  bool bias = true, residual = false;
  ops::Act act = ops::Act::None;
};

double act_ref(double v, ops::Act a) {
  if (a == ops::Act::Gelu) return 0.5 * v * (1 + std::erf(v / std::sqrt(2.0)));
  if (a == ops::Act::Silu) return v / (1 + std::exp(-v));
  return v;
}

// x is NHWC [n, h, w, ldx] read at channels [x_off, x_off + cin); w is [cout, cin, k, k].
// Returns [n, ho, wo, cout] without bias, activation or residual.
std::vector<double> conv_ref(const std::vector<float>& x, int n, int h, int w, int ldx, int x_off,
                             const std::vector<float>& wt, int cin, int cout, int k, int s, int p) {
  const int ho = (h + 2 * p - k) / s + 1, wo = (w + 2 * p - k) / s + 1;
  std::vector<double> y(size_t(n) * ho * wo * cout, 0.0);
  for (int b = 0; b < n; ++b)
    for (int oy = 0; oy < ho; ++oy)
      for (int ox = 0; ox < wo; ++ox)
        for (int o = 0; o < cout; ++o) {
          double acc = 0;
          for (int ky = 0; ky < k; ++ky) {
            const int iy = oy * s - p + ky;
            if (iy < 0 || iy >= h) continue;
            for (int kx = 0; kx < k; ++kx) {
              const int ix = ox * s - p + kx;
              if (ix < 0 || ix >= w) continue;
              const float* px = &x[((size_t(b) * h + iy) * w + ix) * ldx + x_off];
              for (int i = 0; i < cin; ++i)
                acc += double(px[i]) * wt[((size_t(o) * cin + i) * k + ky) * k + kx];
            }
          }
          y[((size_t(b) * ho + oy) * wo + ox) * cout + o] = acc;
        }
  return y;
}

// float32 accumulation over k*k*cin products of size ~1.
double tolerance(int cin, int k) {
  return 8e-6 * std::sqrt(double(cin) * k * k);
}

// small_tiles: the 32x32 tiles (64 work-items) of devices with small work-groups.
// px, width: the CPU blocking forced (test::force_conv_blocking; zeros: the device's).
Graph make_graph(KernelStyle style, bool small_tiles = false, std::array<int, 3> px = {0, 0, 0},
                 int width = 0) {
  Graph g(test::device(), test::graph_options());
  Tuning t = g.tuning();
  t.conv = style;
  t.conv_winograd = 0;  // the direct kernels, also under WAFT_WINOGRAD (tests/test_winograd.cpp)
  if (small_tiles) t.gemm_tm = t.gemm_tn = 32;
  test::force_conv_blocking(t, px, width);
  g.set_tuning(t);
  return g;
}

void run_case(const Case& c, KernelStyle style, bool small_tiles = false,
              std::array<int, 3> px = {0, 0, 0}, int width = 0) {
  const int ho = ops::conv2d_out_size(c.h, c.k, c.stride, c.pad);
  const int wo = ops::conv2d_out_size(c.w, c.k, c.stride, c.pad);
  if (test::skip_large(double(c.n) * ho * wo * c.cout * c.cin * c.k * c.k,
                       std::string("conv2d ") + style_name(style) + " " + std::to_string(c.h) +
                           "x" + std::to_string(c.w) + " " + std::to_string(c.cin) + "->" +
                           std::to_string(c.cout) + " k" + std::to_string(c.k),
                       style == KernelStyle::Tiled))
    return;
  Graph g = make_graph(style, small_tiles, px, width);
  const auto xv = test::random_vector(size_t(c.n) * c.h * c.w * c.cin, 31);
  const auto wv = test::random_vector(size_t(c.cout) * c.cin * c.k * c.k, 32);
  const auto bv = test::random_vector(c.cout, 33);
  const auto rv = test::random_vector(size_t(c.n) * ho * wo * c.cout, 34);
  const TensorId x = g.input("x", Shape{c.n, c.h, c.w, c.cin});
  const auto w =
      ops::upload_conv2d(g, "conv", wv, c.bias ? bv : std::vector<float>{}, c.cout, c.cin, c.k);
  ops::ConvEpilogue e;
  e.act = c.act;
  TensorId r = kNoTensor;
  if (c.residual) {
    r = g.input("r", Shape{c.n, ho, wo, c.cout});
    e.residual = r;
  }
  const TensorId y = ops::conv2d(g, "conv", x, w, c.stride, c.pad, e);
  g.mark_output(y);
  std::vector<std::pair<TensorId, std::vector<float>>> in{{x, xv}};
  if (c.residual) in.push_back({r, rv});
  test::run_graph(g, in);

  const auto acc = conv_ref(xv, c.n, c.h, c.w, c.cin, 0, wv, c.cin, c.cout, c.k, c.stride, c.pad);
  std::vector<float> ref(acc.size());
  for (size_t i = 0; i < acc.size(); ++i) {
    const int o = int(i % c.cout);
    double v = act_ref(acc[i] + (c.bias ? bv[o] : 0.0), c.act);
    if (c.residual) v += rv[i];
    ref[i] = float(v);
  }
  const std::string label =
      std::string("conv2d ") + style_name(style) + (small_tiles ? "32" : "") +
      test::conv_blocking_label(px, width) + " n" + std::to_string(c.n) + " " +
      std::to_string(c.h) + "x" + std::to_string(c.w) + " " + std::to_string(c.cin) + "->" +
      std::to_string(c.cout) + " k" + std::to_string(c.k) + " s" + std::to_string(c.stride) + " p" +
      std::to_string(c.pad) + (c.bias ? " bias" : "") + (c.residual ? " res" : "") +
      (c.act != ops::Act::None ? " act" + std::to_string(int(c.act)) : "");
  test::check_close(g.read(y), ref, tolerance(c.cin, c.k), 1e-5, label);
}

}  // namespace

TEST_CASE("conv2d: kernel sizes, strides, padding and tails, both variants") {
  using ops::Act;
  const Case cases[] = {
      // 3x3 stride 1 pad 1 (ResNet blocks, DPT scratch convs without bias).
      {1, 13, 17, 48, 48, 3, 1, 1},
      {1, 13, 17, 96, 48, 3, 1, 1, false},
      {1, 13, 17, 5, 7, 3, 1, 1},
      {2, 9, 11, 48, 41, 3, 1, 1, true, true},
      {1, 1, 1, 4, 1, 3, 1, 1},
      {1, 6, 20, 36, 100, 3, 1, 1, true, false, Act::Silu},
      // 3x3 stride 2 pad 1 on odd and even sizes.
      {1, 13, 17, 48, 96, 3, 2, 1},
      {2, 16, 22, 96, 192, 3, 2, 1},
      {1, 7, 9, 3, 36, 3, 2, 1, false},
      // 1x1 stride 2 (ResNet skip on the even pixels), stride 1.
      {1, 13, 17, 48, 96, 1, 2, 0},
      {2, 10, 9, 41, 48, 1, 1, 0, true, true},
      // kernel = stride, no padding; also a size that leaves a remainder.
      {1, 12, 20, 48, 48, 2, 2, 0},
      {1, 16, 24, 36, 96, 4, 4, 0},
      {2, 17, 35, 24, 48, 8, 8, 0},
      {1, 13, 17, 48, 5, 2, 2, 0},
      // 14x14 stride-14 patchify of a 3-channel image.
      {1, 28, 42, 3, 384, 14, 14, 0},
      {2, 28, 28, 3, 64, 14, 14, 0, false},
  };
  for (KernelStyle s : {KernelStyle::CPU, KernelStyle::Tiled})
    for (const Case& c : cases) run_case(c, s);
}

TEST_CASE("conv2d: a moderately sized 3x3 ResNet conv with a fused residual") {
  for (KernelStyle s : {KernelStyle::CPU, KernelStyle::Tiled})
    run_case({1, 34, 60, 48, 48, 3, 1, 1, true, true}, s);
}

TEST_CASE("conv2d: reads and writes channel slices, residual in place") {
  // out[..., 7:7+cout] = conv(x[..., 3:3+cin]) + out[..., 7:7+cout]; other channels unchanged.
  for (KernelStyle s : {KernelStyle::CPU, KernelStyle::Tiled}) {
    Graph g = make_graph(s);
    const int n = 2, h = 9, w = 13, cx = 40, cin = 20, cout = 19, co = 30, k = 3;
    const auto xv = test::random_vector(size_t(n) * h * w * cx, 41);
    const auto wv = test::random_vector(size_t(cout) * cin * k * k, 42);
    const auto bv = test::random_vector(cout, 43);
    const auto ov = test::random_vector(size_t(n) * h * w * co, 44);
    const TensorId x = g.input("x", Shape{n, h, w, cx});
    const TensorId out = g.input("out", Shape{n, h, w, co});
    g.mark_output(out);
    const auto cw = ops::upload_conv2d(g, "conv", wv, bv, cout, cin, k);
    ops::ConvEpilogue e;
    e.residual = out;
    e.residual_offset = 7;
    ops::conv2d_into(g, "conv", x, 3, cw, 1, 1, out, 7, e);
    test::run_graph(g, {{x, xv}, {out, ov}});
    const auto acc = conv_ref(xv, n, h, w, cx, 3, wv, cin, cout, k, 1, 1);
    std::vector<float> ref = ov;
    for (size_t p = 0; p < size_t(n) * h * w; ++p)
      for (int o = 0; o < cout; ++o)
        ref[p * co + 7 + o] = float(acc[p * cout + o] + bv[o] + ov[p * co + 7 + o]);
    test::check_close(g.read(out), ref, tolerance(cin, k), 1e-5,
                      std::string("conv2d slice in-place residual ") + style_name(s));
  }
}

TEST_CASE("conv2d: shape errors are reported") {
  Graph g(test::device(), test::graph_options());
  const TensorId x = g.input("x", Shape{1, 8, 8, 4});
  const auto w = ops::upload_conv2d(g, "conv", test::random_vector(2 * 4 * 9, 1), {}, 2, 4, 3);
  const TensorId bad = g.tensor("bad", Shape{1, 7, 8, 2});
  CHECK_THROWS_AS(ops::conv2d_into(g, "conv", x, 0, w, 1, 1, bad, 0), Error);
  CHECK_THROWS_AS(ops::conv2d_into(g, "conv", x, 1, w, 1, 1, bad, 0), Error);
  const TensorId tiny = g.input("tiny", Shape{1, 1, 1, 4});
  CHECK_THROWS_AS(ops::conv2d(g, "conv", tiny, w, 1, 0), Error);
}

TEST_CASE("conv2d: tiled variant with 32x32 tiles") {
  run_case({2, 9, 11, 48, 41, 3, 2, 1, true, true}, KernelStyle::Tiled, true);
}

TEST_CASE("conv2d: every CPU blocking (1, 2, 3 channel vectors x 2, 3, 4, 6, 8 pixels)") {
  // Width 16: 16, 32 and 48 output channels select 1, 2 and 3 vectors; width 8: one vector for
  // all. Image widths 13 and 7 leave tails. Each column of the px table holds every size.
  const Case cases[] = {{1, 9, 13, 8, 16, 3, 1, 1},
                        {1, 9, 13, 8, 32, 3, 1, 1, true, true},
                        {2, 5, 7, 12, 48, 3, 2, 1},
                        {1, 9, 13, 8, 41, 3, 1, 1}};
  for (int width : {8, 16})
    for (const std::array<int, 3> px :
         {std::array<int, 3>{8, 4, 2}, std::array<int, 3>{6, 3, 3}, std::array<int, 3>{4, 2, 6},
          std::array<int, 3>{2, 8, 8}, std::array<int, 3>{3, 6, 4}})
      for (const Case& c : cases) run_case(c, KernelStyle::CPU, false, px, width);
}
