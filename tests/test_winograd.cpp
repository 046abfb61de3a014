// kernels/winograd.cl (F(2x2,3x3), F(4x4,3x3) and F(6x6,3x3), through conv2d_into's dispatch)
// against a plain direct convolution over PyTorch's weight layout in double, with every epilogue,
// odd sizes, channel slices of input, output and residual, batch 2, and both micro-kernel shapes
// (AVX-512: 8 tiles x up to 48 channels; AVX2: 6 x 16) at their full runs and at the shorter
// ones of ops::winograd_run_tiles.
//
// Error (inputs and weights uniform in [-1, 1), measured on PoCL 3.1, AVX-512, 2026-12-15),
// as a fraction of the direct test's tolerance 8e-6 * sqrt(9 cin) (tests/test_conv2d.cpp):
//  - F(2,3) at most 0.13 (384 channels; 0.05 at 48), below the direct kernel's own error: on
//    34x60, 48 -> 48 it was 8.1e-6 against the direct kernel's 3.0e-5 (0.27x). Its transforms
//    have coefficients 0, +-1, +-1/2 only, and each product sums 48 terms instead of 432.
//  - F(4,3) at most 1.68 (448 channels; 1.55 at 384, 1.0 to 1.2 at 48 to 192): 2.0e-4 on 34x60,
//    48 -> 48, 6.8x the direct kernel's error (the 1/6, 1/24 of G and the 4, 5, 8 of B and A).
//  - F(6,3) (Zen 3, AVX2, 2026-12-18; F(2,3) and F(4,3) gave the figures above again) at most
//    3.7 (384 channels; 3.0 at 448, 2.0 at 192): 2.9e-4 on 34x60, 48 -> 48, 10x the direct
//    kernel's error (the 1/90 and 32/45 of G, the 21/4 and 17/4 of B, the 32 of A).
//  - The 448-channel case moved from 5x31 to 5x28 pixels (full runs of 7 tiles at m = 4) that
//    day: its inputs with it, and F(4,3)'s error there to 3.1.
// Tolerances: the direct one for F(2,3), 5 times it for F(4,3), 10 times for F(6,3) (margins
// of 8, 1.6 and 2.7).
// End to end (WAFT_WINOGRAD=4, tests/test_model.cpp) the official fixtures' errors grew by up to
// 2.6x and stayed within 53 % of their unchanged tolerances; with WAFT_WINOGRAD=6 (2026-12-18,
// tiny-s and tiny-a) within 61 % (direct: 22 %, F(4,3): 35 %), a median 1.17x F(4,3)'s.
#include <cmath>
#include <cstdlib>
#include <cstring>

#include "host/ops/conv2d.hpp"
#include "host/ops/winograd.hpp"
#include "host/tuning_db.hpp"
#include "tests/harness.hpp"

using namespace waft;

namespace {

enum class Res { None, Separate, InPlace };

struct Case {
  int n, h, w, cin, cout;
  bool bias = true;
  Res res = Res::None;
  ops::Act act = ops::Act::None;
  int x_extra = 0, x_off = 0;      // input tensor has cin + x_extra channels, read at x_off
  int out_extra = 0, out_off = 0;  // output tensor has cout + out_extra, written at out_off
};

double act_ref(double v, ops::Act a) {
  if (a == ops::Act::Gelu) return 0.5 * v * (1 + std::erf(v / std::sqrt(2.0)));
  if (a == ops::Act::Silu) return v / (1 + std::exp(-v));
  return v;
}

// Direct 3x3, stride 1, pad 1 convolution in double: x NHWC [n, h, w, ldx] read at channels
// [x_off, x_off + cin), w [cout, cin, 3, 3]; returns [n, h, w, cout] before the epilogue.
std::vector<double> conv3x3_ref(const std::vector<float>& x, int n, int h, int w, int ldx,
                                int x_off, const std::vector<float>& wt, int cin, int cout) {
  std::vector<double> y(size_t(n) * h * w * cout, 0.0);
  for (int b = 0; b < n; ++b)
    for (int oy = 0; oy < h; ++oy)
      for (int ox = 0; ox < w; ++ox)
        for (int o = 0; o < cout; ++o) {
          double acc = 0;
          for (int ky = 0; ky < 3; ++ky) {
            const int iy = oy - 1 + ky;
            if (iy < 0 || iy >= h) continue;
            for (int kx = 0; kx < 3; ++kx) {
              const int ix = ox - 1 + kx;
              if (ix < 0 || ix >= w) continue;
              const float* px = &x[((size_t(b) * h + iy) * w + ix) * ldx + x_off];
              for (int i = 0; i < cin; ++i)
                acc += double(px[i]) * wt[((size_t(o) * cin + i) * 3 + ky) * 3 + kx];
            }
          }
          y[((size_t(b) * h + oy) * w + ox) * cout + o] = acc;
        }
  return y;
}

// The direct test's bound times the transform's error growth (measured above).
constexpr double kTolFactor2 = 1, kTolFactor4 = 5, kTolFactor6 = 10;
double tolerance(int cin, int m) {
  const double f = m == 6 ? kTolFactor6 : m == 4 ? kTolFactor4 : kTolFactor2;
  return f * 8e-6 * std::sqrt(9.0 * cin);
}

// m: 0 = the direct conv2d_cpu (for the error ratio in the messages), else F(m x m, 3x3).
// narrow: the AVX2 micro-kernel (6 tiles x 16 channels). group: runs a pass over U forced
// (Tuning::winograd_run_group), 0: the device's rule.
test::Diff run_case(const Case& c, int m, bool narrow, int group = 0) {
  Graph g(test::device(), test::graph_options());
  Tuning t = g.tuning();
  t.conv = KernelStyle::CPU;
  t.conv_winograd = m;
  t.winograd_run_group = group;
  if (narrow) t.native_float_width = 8;
  g.set_tuning(t);
  const int cx = c.cin + c.x_extra, co = c.cout + c.out_extra;
  const auto xv = test::random_vector(size_t(c.n) * c.h * c.w * cx, 51);
  const auto wv = test::random_vector(size_t(c.cout) * c.cin * 9, 52);
  const auto bv = test::random_vector(c.cout, 53);
  const auto ov = test::random_vector(size_t(c.n) * c.h * c.w * co, 54);
  const int rc = c.cout + 3, r_off = 2;  // a separate residual is a slice of a wider tensor
  const auto rv = test::random_vector(size_t(c.n) * c.h * c.w * rc, 55);
  const TensorId x = g.input("x", Shape{c.n, c.h, c.w, cx});
  const TensorId out = g.input("out", Shape{c.n, c.h, c.w, co});
  g.mark_output(out);
  const auto w =
      ops::upload_conv2d(g, "conv", wv, c.bias ? bv : std::vector<float>{}, c.cout, c.cin, 3);
  REQUIRE((w.winograd != kNoTensor) == (m != 0));
  ops::ConvEpilogue e;
  e.act = c.act;
  std::vector<std::pair<TensorId, std::vector<float>>> in{{x, xv}, {out, ov}};
  if (c.res == Res::Separate) {
    e.residual = g.input("r", Shape{c.n, c.h, c.w, rc});
    e.residual_offset = r_off;
    in.push_back({e.residual, rv});
  } else if (c.res == Res::InPlace) {
    e.residual = out;
    e.residual_offset = c.out_off;
  }
  ops::conv2d_into(g, "conv", x, c.x_off, w, 1, 1, out, c.out_off, e);
  // The dispatch must have taken the path under test.
  REQUIRE(g.nodes().back().kernel == (m ? "winograd_cpu" : "conv2d_cpu"));
  if (m) {
    // The scratch the launcher passes must hold what the kernel indexes: rg runs' V (A2 x C16 x
    // RM floats) and M (A2 x RM x CN), from the kernel's layout, its build options and its
    // argument rg (the 19th of winograd_cpu's, kernels/winograd.cl).
    const NodeDesc& node = g.nodes().back();
    const auto option = [&](const std::string& name) {
      const size_t at = node.options.find(" -D" + name + "=");
      REQUIRE(at != std::string::npos);
      return std::atoi(node.options.c_str() + at + 4 + name.size());
    };
    REQUIRE(node.args.at(18).kind == Arg::Kind::Int);
    const int rg = node.args.at(18).i, rm = option("RM"), nv = option("NV");
    const size_t a2 = size_t(m + 2) * (m + 2), c16 = (c.cin + 15) / 16 * 16;
    size_t local = 0;
    for (const Arg& a : node.args)
      if (a.kind == Arg::Kind::Local) local = a.local_bytes;
    CHECK(local == sizeof(float) * rg * a2 * rm * (c16 + 16 * nv));
    CHECK(rg >= 1);
    // The group asked for, or fewer where the row has fewer runs or the local memory holds
    // fewer; at m = 2 (runs of at most 8 tiles, 64 KiB at 48 channels) all of it on PoCL's
    // 512 KiB.
    if (group) CHECK(rg <= group);
    if (group && m == 2 && g.device().info().local_mem_bytes >= 512 * 1024) CHECK(rg == group);
  }
  test::run_graph(g, in);

  const auto acc = conv3x3_ref(xv, c.n, c.h, c.w, cx, c.x_off, wv, c.cin, c.cout);
  std::vector<float> ref = ov;  // channels outside the slice stay as they were
  for (size_t p = 0; p < size_t(c.n) * c.h * c.w; ++p)
    for (int o = 0; o < c.cout; ++o) {
      double v = act_ref(acc[p * c.cout + o] + (c.bias ? bv[o] : 0.0), c.act);
      if (c.res == Res::Separate) v += rv[p * rc + r_off + o];
      if (c.res == Res::InPlace) v += ov[p * co + c.out_off + o];
      ref[p * co + c.out_off + o] = float(v);
    }
  const std::string label = std::string(m ? "winograd F(" + std::to_string(m) + ",3)" : "direct") +
                            (narrow ? " narrow" : "") + " n" + std::to_string(c.n) + " " +
                            std::to_string(c.h) + "x" + std::to_string(c.w) + " " +
                            std::to_string(c.cin) + "->" + std::to_string(c.cout) +
                            (c.bias ? " bias" : "") +
                            (c.res == Res::Separate  ? " res"
                             : c.res == Res::InPlace ? " res-in-place"
                                                     : "") +
                            (c.act != ops::Act::None ? " act" + std::to_string(int(c.act)) : "") +
                            (c.x_extra || c.out_extra ? " slices" : "") +
                            (group ? " runs a pass " + std::to_string(group) : "");
  return test::check_close(g.read(out), ref, tolerance(c.cin, m ? m : 2), 1e-5, label);
}

const Case kCases[] = {
    // Sizes that are and are not multiples of 2, 4 and 6, down to one pixel.
    {1, 13, 17, 48, 48},
    // Rows of 8 and 6 tiles at m = 6: runs of 8 (AVX-512) and 6 (AVX2) tiles, the limits.
    {1, 13, 48, 48, 48},
    {1, 9, 36, 48, 48, true, Res::Separate},
    {1, 16, 24, 48, 48, false},
    {1, 1, 1, 4, 1},
    {1, 2, 3, 5, 7},
    {2, 9, 11, 48, 41, true, Res::Separate},
    {2, 5, 7, 20, 33, true, Res::None, ops::Act::Gelu},
    {1, 6, 20, 36, 100, true, Res::None, ops::Act::Silu},
    {1, 10, 9, 96, 96, true, Res::Separate, ops::Act::Silu},
    {1, 7, 12, 192, 48, false},
    // Channel slices: read x[..., 3:3+cin], write out[..., 7:7+cout], residual in place.
    {2, 9, 13, 20, 19, true, Res::InPlace, ops::Act::None, 20, 3, 11, 7},
    {1, 11, 6, 48, 48, true, Res::InPlace, ops::Act::Silu, 5, 5, 48, 48},
};

}  // namespace

TEST_CASE("winograd: F(2,3), F(4,3) and F(6,3) against the direct convolution, every epilogue") {
  for (int m : {2, 4, 6})
    for (bool narrow : {false, true})
      for (const Case& c : kCases) run_case(c, m, narrow);
}

TEST_CASE(
    "winograd: wide inputs (448 channels: 7 tiles a run at m = 4, 4 at m = 6, for the scratch)") {
  for (int m : {2, 4, 6}) {
    run_case({1, 9, 15, 384, 64, true, Res::Separate}, m, false);
    // 28 columns: 7 tiles at m = 4, a full run of the 7 the scratch allows (m = 6: 5 tiles, 4
    // allowed, runs of 3).
    run_case({1, 5, 28, 448, 48, false, Res::None, ops::Act::Silu}, m, false);
  }
}

TEST_CASE("winograd: runs grouped over one pass of U, the last group of a work-item partial") {
  // Each work-item takes at least a group of runs (ops::winograd_conv3x3_into) and the last
  // run of a row may be partial. On AVX2 (6 tile rows at most):
  //  - m = 2, 98 columns: 49 tiles in 10 runs of 5, the last with 4. Groups of 3: 4 work-items
  //    a row with 3, 3, 3 and 1 runs (a group of one, the partial run); groups of 4: 4, 4, 2.
  //  - m = 6, 17 columns: 17 tiles in 3 runs of 6, the last with 5. Groups of 2: 2 runs, then
  //    1 (the partial run alone); groups of 3: one group with the partial run last.
  // AVX-512's runs are longer (m = 2: 9 runs of 6); the checks hold for any split.
  const Case wide{1, 7, 98, 48, 48, true, Res::Separate};
  const Case narrow_in_place{1, 5, 17, 20, 33, true, Res::InPlace, ops::Act::Gelu, 0, 0, 4, 2};
  for (bool narrow : {false, true}) {
    for (int group : {3, 4}) run_case(wide, 2, narrow, group);
    for (int group : {2, 3}) run_case({1, 7, 17, 48, 48, true, Res::Separate}, 6, narrow, group);
    run_case(narrow_in_place, 6, narrow, 2);
    run_case({2, 5, 98, 20, 33, true, Res::None, ops::Act::Gelu}, 2, narrow, 3);
  }
}

TEST_CASE("winograd: runs a pass over U, forced or as half the L2 holds") {
  Tuning t;
  t.winograd_group_bytes = 256 * 1024;
  // F(6x6), 48 channels, runs of 5 tiles: 80 KiB of scratch each; 2 compute units.
  const size_t run = 80 * 1024, budget = 512 * 1024;
  CHECK(ops::winograd_run_group(t, run, budget, 16, 736, 2) == 3);  // 240 KiB of the 256
  CHECK(ops::winograd_run_group(t, run, budget, 2, 736, 2) == 2);   // no more than a row's runs
  CHECK(ops::winograd_run_group(t, 300 * 1024, budget, 16, 736, 2) == 1);
  // Groups each, at least 4 work-items a compute unit: 12 runs on 2 units allow 1 a group, 48
  // allow 6 (the L2 share 3); on 16 units 48 allow 1.
  CHECK(ops::winograd_run_group(t, run, budget, 2, 12, 2) == 1);
  CHECK(ops::winograd_run_group(t, run, budget, 4, 48, 2) == 3);
  CHECK(ops::winograd_run_group(t, run, budget, 4, 48, 16) == 1);
  t.winograd_group_bytes = 0;  // GPUs: one run a pass
  CHECK(ops::winograd_run_group(t, run, budget, 16, 736, 2) == 1);
  t.winograd_run_group = 5;  // forced, within the local memory: 400 of 512 KiB, any parallelism
  CHECK(ops::winograd_run_group(t, run, budget, 16, 12, 16) == 5);
  t.winograd_run_group = 1 << 30;  // as many as the local memory holds, at once
  CHECK(ops::winograd_run_group(t, run, budget, 16, 736, 2) == 6);
  CHECK(ops::winograd_run_group(t, 600 * 1024, budget, 16, 736, 2) == 1);  // not even one fits
}

TEST_CASE("winograd: error against the direct kernel on a ResNet-block shape") {
  // Reported beside each other (the MESSAGE lines) for the comment at the top.
  const Case c{1, 34, 60, 48, 48, true, Res::Separate};
  const double direct = run_case(c, 0, false).max_abs;
  for (int m : {2, 4, 6}) {
    const double wino = run_case(c, m, false).max_abs;
    MESSAGE("F(" << m << ",3) max abs err " << wino << " = " << wino / direct << " x direct");
  }
}

TEST_CASE("winograd: other strides and kernels keep the direct kernel") {
  Graph g(test::device(), test::graph_options());
  Tuning t = g.tuning();
  t.conv = KernelStyle::CPU;
  t.conv_winograd = 4;
  g.set_tuning(t);
  const TensorId x = g.input("x", Shape{1, 8, 8, 16});
  const auto w3 = ops::upload_conv2d(g, "w3", test::random_vector(16 * 16 * 9, 1), {}, 16, 16, 3);
  const auto w1 = ops::upload_conv2d(g, "w1", test::random_vector(16 * 16, 2), {}, 16, 16, 1);
  CHECK(w3.winograd != kNoTensor);
  CHECK(w1.winograd == kNoTensor);
  // Known to be strided (or padded otherwise): no transformed weights, which it would never use.
  const auto w3s2 =
      ops::upload_conv2d(g, "w3s2", test::random_vector(16 * 16 * 9, 3), {}, 16, 16, 3, 2, 1);
  const auto w3p0 =
      ops::upload_conv2d(g, "w3p0", test::random_vector(16 * 16 * 9, 4), {}, 16, 16, 3, 1, 0);
  CHECK(w3s2.winograd == kNoTensor);
  CHECK(w3p0.winograd == kNoTensor);
  CHECK(w3s2.w != kNoTensor);
  ops::conv2d(g, "s2 known", x, w3s2, 2, 1);
  CHECK(g.nodes().back().kernel == "conv2d_cpu");
  ops::conv2d(g, "s2", x, w3, 2, 1);
  CHECK(g.nodes().back().kernel == "conv2d_cpu");
  ops::conv2d(g, "p0", x, w3, 1, 0);
  CHECK(g.nodes().back().kernel == "conv2d_cpu");
  ops::conv2d(g, "k1", x, w1, 1, 0);
  CHECK(g.nodes().back().kernel == "conv2d_cpu");
  ops::conv2d(g, "wino", x, w3, 1, 1);
  CHECK(g.nodes().back().kernel == "winograd_cpu");
}

TEST_CASE("winograd: each 3x3 convolution takes the stored transform of its shape class") {
  // ops::conv3x3_winograd_choice: the class nearer in log(cin x cout), 48 -> 48 or 384 -> 384
  // (a tie, 384 -> 48, goes to the first). Stored choices that differ per class, F(6x6) and
  // F(4x4), must reach each layer's transformed weights (alpha^2 = 64 or 36 rows).
  CHECK(ops::conv3x3_winograd_key(48, 48) == "3x3 s1 c=48");
  CHECK(ops::conv3x3_winograd_key(96, 96) == "3x3 s1 c=48");
  CHECK(ops::conv3x3_winograd_key(384, 48) == "3x3 s1 c=48");
  CHECK(ops::conv3x3_winograd_key(48, 384) == "3x3 s1 c=48");
  CHECK(ops::conv3x3_winograd_key(192, 192) == "3x3 s1 c=384");
  CHECK(ops::conv3x3_winograd_key(384, 384) == "3x3 s1 c=384");
  CHECK(ops::conv3x3_winograd_key(768, 384) == "3x3 s1 c=384");
  if (tune_mode() == TuneMode::Off) {
    MESSAGE("WAFT_TUNE=off: every 3x3 convolution is direct; nothing to route");
    return;
  }
  auto dev = test::device_with_memory_tuning();
  if (dev->tuning().conv != KernelStyle::CPU) {
    MESSAGE("the device runs the tiled convolutions: no Winograd choice to route");
    return;
  }
  Graph g(dev);
  Tuning t = g.tuning();
  t.conv_winograd = -1;  // the stored choices, whatever WAFT_WINOGRAD says
  g.set_tuning(t);
  for (const auto& [key, m] : {std::pair<std::string, int>{"3x3 s1 c=48", 6}, {"3x3 s1 c=384", 4}})
    dev->tuning_db().store("winograd", key,
                           {{"m", m}, {"heuristic", g.tuning().heuristic_name("winograd", key)}});
  struct Layer {
    int cin, cout, m;
  };
  for (const Layer& l : {Layer{48, 48, 6}, Layer{96, 96, 6}, Layer{384, 48, 6}, Layer{192, 192, 4},
                         Layer{384, 384, 4}}) {
    CAPTURE(l.cin);
    CAPTURE(l.cout);
    CHECK(ops::conv3x3_winograd_choice(g, l.cin, l.cout) == l.m);
    const std::string name = "c" + std::to_string(l.cin) + "_" + std::to_string(l.cout);
    const auto w = ops::upload_conv2d(g, name, std::vector<float>(size_t(l.cout) * l.cin * 9, 0.f),
                                      {}, l.cout, l.cin, 3);
    REQUIRE(w.winograd != kNoTensor);
    CHECK(g.shape(w.winograd).h == (l.m + 2) * (l.m + 2));
  }
}

TEST_CASE("winograd: tiles a run, the fewest computed past the row's end") {
  // (tiles_x, register limit) -> tiles a run: the limit unless a run down to 3/4 of it
  // computes fewer tiles in all (ceil(tiles_x / r) * r), the longer run on a tie.
  CHECK(ops::winograd_run_tiles(80, 6) == 5);   // 16 runs of 5 = 80, against 14 of 6 = 84
  CHECK(ops::winograd_run_tiles(120, 6) == 6);  // a multiple of 6
  CHECK(ops::winograd_run_tiles(60, 8) == 6);   // 8: 64, 7: 63, 6: 60
  CHECK(ops::winograd_run_tiles(8, 6) == 5);    // 6: 12, 5: 10 (4 would give 8: below 3/4)
  CHECK(ops::winograd_run_tiles(3, 6) == 5);    // one run: 6 or 5 tiles
  CHECK(ops::winograd_run_tiles(10, 4) == 4);   // 4: 12, 3: 12, a tie
  CHECK(ops::winograd_run_tiles(7, 3) == 3);    // 3/4 of 3 rounds up to 3: no choice
  CHECK(ops::winograd_run_tiles(5, 1) == 1);
}

TEST_CASE("winograd: weight transform errors are reported") {
  CHECK_THROWS_AS(ops::winograd_alpha2(3), Error);
  CHECK_THROWS_AS(ops::winograd_transform_weight(std::vector<float>(10), 2, 2, 4, 1), Error);
}

TEST_CASE("winograd: weight transform against U = G g G^T element by element, with its packing") {
  // The plain definition, one kernel at a time, in double and in the transform's order (t = G g,
  // then U = t G^T, each sum from 0 in index order), so the packed values must match bit for
  // bit; every other entry (input channels past cin, outputs past cout) must be zero.
  for (int m : {2, 4, 6})
    for (int nv : {1, 2, 3})
      for (auto [cout, cin] : {std::pair{48, 48}, std::pair{37, 5}, std::pair{1, 17}}) {
        const int alpha = m + 2, a2 = alpha * alpha, cn = 16 * nv, k16 = (cin + 15) / 16 * 16;
        const int blocks = (cout + cn - 1) / cn;
        const auto w = test::random_vector(size_t(cout) * cin * 9, 70 + m * 3 + nv);
        const std::vector<float> u = ops::winograd_transform_weight(w, cout, cin, m, nv);
        REQUIRE(u.size() == size_t(blocks) * a2 * k16 * cn);
        const std::vector<double> G = ops::winograd_g(m);
        std::vector<float> ref(u.size(), 0.f);
        for (int o = 0; o < cout; ++o)
          for (int ci = 0; ci < cin; ++ci) {
            const float* g = &w[(size_t(o) * cin + ci) * 9];
            for (int i = 0; i < alpha; ++i)
              for (int j = 0; j < alpha; ++j) {
                double uij = 0;
                for (int kx = 0; kx < 3; ++kx) {
                  double t = 0;
                  for (int ky = 0; ky < 3; ++ky) t += G[i * 3 + ky] * g[ky * 3 + kx];
                  uij += t * G[j * 3 + kx];
                }
                ref[((size_t(o / cn) * a2 + i * alpha + j) * k16 + ci) * cn + o % cn] = float(uij);
              }
          }
        INFO("m=" << m << " nv=" << nv << " cout=" << cout << " cin=" << cin);
        CHECK(std::memcmp(u.data(), ref.data(), u.size() * sizeof(float)) == 0);
      }
}
