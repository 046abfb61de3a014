// kernels/warp.cl (both variants) against a plain-loop reference in double.
#include <cmath>

#include "host/ops/warp.hpp"
#include "tests/harness.hpp"

using namespace waft;

namespace {

void set_style(Graph& g, KernelStyle s) {
  Tuning t = g.tuning();
  t.conv = s;
  g.set_tuning(t);
}

// The official disp_warp: x_s = (j - d) W/(W-1) - 0.5, y_s = i H/(H-1) - 0.5, bilinear, zeros.
// Writes channels [off, off + C) of out (ld channels per pixel).
void warp_ref(const std::vector<float>& f, const Shape& s, const std::vector<float>& d, int d_off,
              int d_ld, std::vector<float>& out, int off, int ld) {
  for (int n = 0; n < s.n; ++n)
    for (int i = 0; i < s.h; ++i)
      for (int j = 0; j < s.w; ++j) {
        const size_t p = (size_t(n) * s.h + i) * s.w + j;
        const double xs = (j - double(d[p * d_ld + d_off])) * s.w / (s.w - 1) - 0.5;
        const double ys = double(i) * s.h / (s.h - 1) - 0.5;
        const int x0 = int(std::floor(xs)), y0 = int(std::floor(ys));
        const double lx = xs - x0, ly = ys - y0;
        for (int c = 0; c < s.c; ++c) {
          double acc = 0;
          for (int a = 0; a < 2; ++a)
            for (int b = 0; b < 2; ++b) {
              const int yy = y0 + a, xx = x0 + b;
              if (yy < 0 || yy >= s.h || xx < 0 || xx >= s.w) continue;
              acc += (a ? ly : 1 - ly) * (b ? lx : 1 - lx) *
                     f[((size_t(n) * s.h + yy) * s.w + xx) * s.c + c];
            }
          out[p * ld + off + c] = float(acc);
        }
      }
}

}  // namespace

TEST_CASE("warp: disparity cases, shapes and both variants") {
  struct Case {
    Shape s;
    const char* what;
    float lo, hi;  // disparity range
  };
  const Case cases[] = {
      {{1, 7, 13, 1}, "d=0", 0.f, 0.f},
      {{2, 9, 11, 48}, "d=0", 0.f, 0.f},
      {{2, 9, 11, 48}, "d in [0, 6)", 0.f, 6.f},
      {{1, 7, 13, 1}, "d in [-5, 0)", -5.f, 0.f},
      {{1, 8, 15, 48}, "d in [-20, 30)", -20.f, 30.f},
      {{1, 5, 9, 48}, "d in [40, 1e4): all outside", 40.f, 1e4f},
      {{1, 2, 2, 3}, "2x2 d in [-1, 1)", -1.f, 1.f},
      {{1, 24, 40, 48}, "d in [0, 25)", 0.f, 25.f},  // one moderately sized case
  };
  for (KernelStyle st : {KernelStyle::CPU, KernelStyle::Tiled})
    for (const Case& k : cases) {
      Graph g(test::device(), test::graph_options());
      set_style(g, st);
      const Shape ds{k.s.n, k.s.h, k.s.w, 1};
      const TensorId f = g.input("f", k.s), d = g.input("d", ds);
      const TensorId y = ops::disp_warp(g, "warp", f, d);
      g.mark_output(y);
      const auto fv = test::random_vector(k.s.numel(), 51);
      const auto dv = test::random_vector(ds.numel(), 52, k.lo, k.hi);
      test::run_graph(g, {{f, fv}, {d, dv}});
      std::vector<float> ref(k.s.numel());
      warp_ref(fv, k.s, dv, 0, 1, ref, 0, k.s.c);
      // The sample position is rounded in float (a few ulp of |x_s| <= ~60, weights move by
      // that much times a value difference of at most 2).
      test::check_close(g.read(y), ref, 2e-5, 1e-6,
                        std::string("warp ") + style_name(st) + " " + k.s.str() + " " + k.what);
    }
}

TEST_CASE("warp: into a channel offset, disparity from a channel of a wider tensor") {
  // The delta_proj input [fmap1 (C), warped (C), net (C), disp (1)] with C = 5: warp into
  // channels [5, 10) reading the disparity from channel 15 of the same-layout tensor d.
  for (KernelStyle st : {KernelStyle::CPU, KernelStyle::Tiled}) {
    Graph g(test::device(), test::graph_options());
    set_style(g, st);
    const Shape fs{2, 6, 9, 5}, cs{2, 6, 9, 16};
    const TensorId f = g.input("f", fs), d = g.input("d", cs), out = g.input("out", cs);
    g.mark_output(out);
    ops::disp_warp_into(g, "warp", f, d, out, 5, 15);
    const auto fv = test::random_vector(fs.numel(), 53);
    const auto dv = test::random_vector(cs.numel(), 54, -3.f, 5.f);
    auto ref = test::random_vector(cs.numel(), 55);
    test::run_graph(g, {{f, fv}, {d, dv}, {out, ref}});
    warp_ref(fv, fs, dv, 15, 16, ref, 5, 16);
    test::check_close(g.read(out), ref, 2e-5, 1e-6,
                      std::string("warp into offset 5 of 16 ") + style_name(st));
  }
}

TEST_CASE("warp: a single row or column is refused") {
  Graph g(test::device(), test::graph_options());
  const TensorId f1 = g.input("f1", Shape{1, 1, 8, 4}), d1 = g.input("d1", Shape{1, 1, 8, 1});
  const TensorId f2 = g.input("f2", Shape{1, 8, 1, 4}), d2 = g.input("d2", Shape{1, 8, 1, 1});
  CHECK_THROWS_AS(ops::disp_warp(g, "warp1", f1, d1), Error);
  CHECK_THROWS_AS(ops::disp_warp(g, "warp2", f2, d2), Error);
}
