// kernels/resize.cl (both variants) against plain-loop references in double.
#include <cmath>

#include "host/ops/resize.hpp"
#include "tests/harness.hpp"

using namespace waft;

namespace {

void set_style(Graph& g, KernelStyle s) {
  Tuning t = g.tuning();
  t.conv = s;
  g.set_tuning(t);
}

// align_corners=True source position of output index d.
void src_ac(int d, int in, int out, int& i0, int& i1, double& l) {
  const double s = out > 1 ? double(d) * (in - 1) / (out - 1) : 0.0;
  i0 = std::min(int(std::floor(s)), in - 1);
  i1 = std::min(i0 + 1, in - 1);
  l = s - i0;
}

// out[n, oy, ox, off + c] for an output tensor of `ld` channels (other channels untouched).
void bilinear_ref(const std::vector<float>& x, const Shape& s, int ho, int wo,
                  std::vector<float>& out, int off, int ld) {
  for (int n = 0; n < s.n; ++n)
    for (int oy = 0; oy < ho; ++oy)
      for (int ox = 0; ox < wo; ++ox) {
        int y0, y1, x0, x1;
        double ly, lx;
        src_ac(oy, s.h, ho, y0, y1, ly);
        src_ac(ox, s.w, wo, x0, x1, lx);
        auto at = [&](int yy, int xx, int c) {
          return double(x[((size_t(n) * s.h + yy) * s.w + xx) * s.c + c]);
        };
        for (int c = 0; c < s.c; ++c) {
          const double v = (1 - ly) * ((1 - lx) * at(y0, x0, c) + lx * at(y0, x1, c)) +
                           ly * ((1 - lx) * at(y1, x0, c) + lx * at(y1, x1, c));
          out[((size_t(n) * ho + oy) * wo + ox) * ld + off + c] = float(v);
        }
      }
}

double cubic_w(double x) {  // Keys' kernel, A = -0.75
  const double A = -0.75;
  x = std::fabs(x);
  if (x < 1) return ((A + 2) * x - (A + 3)) * x * x + 1;
  if (x < 2) return ((A * x - 5 * A) * x + 8 * A) * x - 4 * A;
  return 0;
}

// PyTorch bicubic (align_corners=False, scale factor given as ratio = 1/scale) of one grid.
// The source position is taken in float as PyTorch does (the weights are then exact).
void bicubic_ref(const float* x, int hi, int wi, int c, int xld, float* out, int ho, int wo,
                 int old, float rh, float rw) {
  for (int oy = 0; oy < ho; ++oy)
    for (int ox = 0; ox < wo; ++ox) {
      const double sy = double(rh * (float(oy) + 0.5f) - 0.5f);
      const double sx = double(rw * (float(ox) + 0.5f) - 0.5f);
      const int fy = int(std::floor(sy)), fx = int(std::floor(sx));
      for (int ch = 0; ch < c; ++ch) {
        double acc = 0;
        for (int i = -1; i <= 2; ++i)
          for (int j = -1; j <= 2; ++j) {
            const int yy = std::clamp(fy + i, 0, hi - 1), xx = std::clamp(fx + j, 0, wi - 1);
            acc += cubic_w(sy - (fy + i)) * cubic_w(sx - (fx + j)) *
                   x[(size_t(yy) * wi + xx) * xld + ch];
          }
        out[(size_t(oy) * wo + ox) * old + ch] = float(acc);
      }
    }
}

}  // namespace

TEST_CASE("resize: bilinear align_corners=True, shapes and edges, both variants") {
  struct Case {
    Shape in;
    int ho, wo;
  };
  const Case cases[] = {
      {{1, 16, 24, 3}, 14, 21},   // the 16 -> 14 image resize (downscale, no antialias)
      {{2, 5, 7, 48}, 9, 13},     // the DPT x2 upsample (2n - 1), batch 2
      {{1, 5, 7, 1}, 9, 13},      //
      {{1, 1, 10, 3}, 1, 7},      // 1 x N edge
      {{1, 1, 10, 48}, 3, 19},    // a single input row enlarged
      {{2, 6, 4, 3}, 1, 1},       // out == 1: src = 0
      {{1, 32, 48, 48}, 14, 21},  // one moderately sized case
      {{1, 3, 1, 2}, 4, 9},       // a single input column enlarged (no column step)
      {{1, 2, 120, 3}, 2, 105},   // 120 -> 105 as 960 -> 840: runs of 8 stepping past whole columns
      {{1, 4, 200, 3}, 3, 9},     // a strong downscale: a run of 8 spans 175 source columns
  };
  for (KernelStyle st : {KernelStyle::CPU, KernelStyle::Tiled})
    for (const Case& k : cases) {
      Graph g(test::device(), test::graph_options());
      set_style(g, st);
      const TensorId x = g.input("x", k.in);
      const TensorId y = ops::resize_bilinear(g, "up", x, k.ho, k.wo);
      g.mark_output(y);
      const auto xv = test::random_vector(k.in.numel(), 31);
      test::run_graph(g, {{x, xv}});
      std::vector<float> ref(size_t(k.in.n) * k.ho * k.wo * k.in.c);
      bilinear_ref(xv, k.in, k.ho, k.wo, ref, 0, k.in.c);
      test::check_close(g.read(y), ref, 2e-6, 1e-6,
                        std::string("bilinear ") + style_name(st) + " " + k.in.str() + " -> " +
                            std::to_string(k.ho) + "x" + std::to_string(k.wo));
    }
}

TEST_CASE("resize: bilinear into a channel offset keeps the other channels") {
  // 19 channels at 17 of 40; 3 (bilinear_cpu's image path) at 3 of 6, as the encoder's resize
  // writes the pair side by side.
  struct Case {
    int c, off, ld;
  };
  for (KernelStyle st : {KernelStyle::CPU, KernelStyle::Tiled})
    for (const Case& k : {Case{19, 17, 40}, Case{3, 3, 6}}) {
      Graph g(test::device(), test::graph_options());
      set_style(g, st);
      const Shape in{2, 7, 5, k.c};
      const TensorId x = g.input("x", in);
      const TensorId out = g.input("out", Shape{2, 13, 9, k.ld});
      g.mark_output(out);
      ops::resize_bilinear_into(g, "up", x, out, k.off);
      const auto xv = test::random_vector(in.numel(), 32);
      auto ref = test::random_vector(g.shape(out).numel(), 33);
      test::run_graph(g, {{x, xv}, {out, ref}});
      bilinear_ref(xv, in, 13, 9, ref, k.off, k.ld);
      test::check_close(g.read(out), ref, 2e-6, 1e-6,
                        "bilinear into offset " + std::to_string(k.off) + " of " +
                            std::to_string(k.ld) + " " + style_name(st));
    }
}

TEST_CASE("resize: bicubic pos-embed (37x37 -> h x w, ratio 37/(h+0.1)), both variants") {
  const int C = 8;
  const std::pair<int, int> sizes[] = {{3, 5}, {8, 12}, {40, 60}};
  const auto grid = test::random_vector(37 * 37 * C, 41);
  for (KernelStyle st : {KernelStyle::CPU, KernelStyle::Tiled})
    for (auto [h, w] : sizes) {
      Graph g(test::device(), test::graph_options());
      set_style(g, st);
      const TensorId x = g.input("grid", Shape{1, 37, 37, C});
      const float rh = ops::pos_embed_ratio(h), rw = ops::pos_embed_ratio(w);
      const TensorId y = ops::resize_bicubic(g, "pos", x, h, w, rh, rw);
      g.mark_output(y);
      test::run_graph(g, {{x, grid}});
      std::vector<float> ref(size_t(h) * w * C);
      bicubic_ref(grid.data(), 37, 37, C, C, ref.data(), h, w, C, rh, rw);
      // 16 taps of |weight| <= 1.2 on values in [-1, 1], weights rounded in float (src is
      // rounded as in the reference; an fma there would cost up to ~5e-6).
      test::check_close(g.read(y), ref, 3e-6, 1e-6,
                        std::string("bicubic ") + style_name(st) + " 37x37x8 -> " +
                            std::to_string(h) + "x" + std::to_string(w));
    }
}

TEST_CASE("resize: bicubic between grids stored inside token sequences") {
  // Input: [2, 1, 1 + 9*11, 20] with the 9x11 grid after one class token; output grid 6x4 at
  // pixel 1 of [2, 1, 1 + 24, 20], channel offset 0 of 20 (the class rows keep their values).
  const int C = 20, hi = 9, wi = 11, ho = 6, wo = 4;
  const float rh = ops::bicubic_ratio(double(ho) / hi * 1.01),
              rw = ops::bicubic_ratio(double(wo) / wi * 0.97);
  for (KernelStyle st : {KernelStyle::CPU, KernelStyle::Tiled}) {
    Graph g(test::device(), test::graph_options());
    set_style(g, st);
    const TensorId x = g.input("x", Shape{2, 1, 1 + hi * wi, C});
    const TensorId out = g.input("out", Shape{2, 1, 1 + ho * wo, C});
    g.mark_output(out);
    ops::resize_bicubic_into(g, "pos", x, out, rh, rw, {hi, wi, 1}, {ho, wo, 1});
    const auto xv = test::random_vector(g.shape(x).numel(), 42);
    auto ref = test::random_vector(g.shape(out).numel(), 43);
    test::run_graph(g, {{x, xv}, {out, ref}});
    for (int n = 0; n < 2; ++n)
      bicubic_ref(xv.data() + (size_t(n) * (1 + hi * wi) + 1) * C, hi, wi, C, C,
                  ref.data() + (size_t(n) * (1 + ho * wo) + 1) * C, ho, wo, C, rh, rw);
    test::check_close(g.read(out), ref, 3e-6, 1e-6,
                      std::string("bicubic token grids ") + style_name(st));
  }
}

TEST_CASE("resize: bilinear refuses sizes whose exact positions overflow the kernel's int") {
  // out_w * (in_w - 1) = 50001 * 49999 > 2^31: an error naming the node, before any launch.
  Graph g(test::device(), test::graph_options());
  const TensorId x = g.input("x", Shape{1, 1, 50000, 1});
  CHECK_THROWS_WITH_AS(ops::resize_bilinear(g, "wide", x, 1, 50001),
                       doctest::Contains("too large for the kernel's integer positions"), Error);
  CHECK_NOTHROW(ops::resize_bilinear(g, "fits", x, 1, 40000));
}
