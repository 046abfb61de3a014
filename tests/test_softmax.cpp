// kernels/softmax.cl against plain-loop references in double, with logits far outside exp's
// float range (the kernels subtract the per-pixel maximum).
#include <algorithm>
#include <cmath>

#include "host/ops/softmax.hpp"
#include "tests/harness.hpp"

using namespace waft;

namespace {

// softmax over x[p, off .. off + n) in double.
std::vector<double> softmax_ref(const std::vector<float>& x, size_t p, int ld, int off, int n) {
  std::vector<double> e(n);
  double m = -INFINITY, s = 0;
  for (int j = 0; j < n; ++j) m = std::max(m, double(x[p * ld + off + j]));
  for (int j = 0; j < n; ++j) s += e[j] = std::exp(double(x[p * ld + off + j]) - m);
  for (double& v : e) v /= s;
  return e;
}

struct Logits {
  const char* what;
  float lo, hi;
};
// [-80, 80]: nearly one-hot; [60, 100]: exp overflows float without the max subtraction;
// [-130, -100]: exp underflows to 0 without it.
const Logits kRanges[] = {{"[-4,4]", -4.f, 4.f},
                          {"[-80,80]", -80.f, 80.f},
                          {"[60,100]", 60.f, 100.f},
                          {"[-130,-100]", -130.f, -100.f}};

// The kernel style (the CPU kernels or the per-element ones) the graph's launchers choose.
void use_style(Graph& g, KernelStyle st) {
  Tuning tu = g.tuning();
  tu.conv = st;
  g.set_tuning(tu);
}

}  // namespace

TEST_CASE("softmax: over all channels and over a channel range") {
  for (const Logits& lg : kRanges)
    for (Shape s : {Shape{1, 1, 1, 1}, Shape{2, 7, 9, 41}, Shape{1, 5, 3, 64}}) {
      Graph g(test::device(), test::graph_options());
      const TensorId x = g.input("x", s);
      const TensorId all = ops::softmax_channels(g, "sm", x);
      // A sub-range written into the middle of a wider tensor.
      const int off = s.c > 4 ? 3 : 0, n = s.c > 4 ? s.c - 5 : s.c;
      Shape ws = s;
      ws.c = n + 7;
      const TensorId wide = g.input("wide", ws);
      ops::softmax_channels_into(g, "sm_range", x, {off, n}, wide, 4);
      g.mark_output(all);
      g.mark_output(wide);
      const auto xv = test::random_vector(s.numel(), 61, lg.lo, lg.hi);
      auto ref_wide = test::random_vector(ws.numel(), 62);
      test::run_graph(g, {{x, xv}, {wide, ref_wide}});
      std::vector<float> ref(s.numel());
      for (size_t p = 0; p < s.pixels(); ++p) {
        const auto e = softmax_ref(xv, p, s.c, 0, s.c);
        for (int j = 0; j < s.c; ++j) ref[p * s.c + j] = float(e[j]);
        const auto r = softmax_ref(xv, p, s.c, off, n);
        for (int j = 0; j < n; ++j) ref_wide[p * ws.c + 4 + j] = float(r[j]);
      }
      const std::string tag = " " + s.str() + " logits " + lg.what;
      test::check_close(g.read(all), ref, 1e-6, 1e-5, "softmax" + tag);
      test::check_close(g.read(wide), ref_wide, 1e-6, 1e-5, "softmax range into offset" + tag);
    }
}

TEST_CASE("softmax: in place") {
  const Shape s{1, 6, 5, 41};
  Graph g(test::device(), test::graph_options());
  const TensorId x = g.input("x", s);
  ops::softmax_channels_into(g, "sm", x, {}, x, 0);
  g.mark_output(x);
  const auto xv = test::random_vector(s.numel(), 63, -80.f, 80.f);
  test::run_graph(g, {{x, xv}});
  std::vector<float> ref(s.numel());
  for (size_t p = 0; p < s.pixels(); ++p) {
    const auto e = softmax_ref(xv, p, s.c, 0, s.c);
    for (int j = 0; j < s.c; ++j) ref[p * s.c + j] = float(e[j]);
  }
  test::check_close(g.read(x), ref, 1e-6, 1e-5, "softmax in place [1,6,5,41]");
}

TEST_CASE("softmax: soft-argmax over 41 bins and the uncertainty pick") {
  const int bins = 41;
  const float step = ops::soft_argmax_step(800.0 / 2, bins);  // MAX_DISP/2 at half resolution
  // Both variants of soft_argmax and softmax_pick: 1, 126 and 527 pixels, the CPU ones' blocks of
  // 16 whole and cut.
  for (KernelStyle st : {KernelStyle::CPU, KernelStyle::Tiled})
    for (const Logits& lg : kRanges)
      for (Shape s : {Shape{1, 1, 1, bins}, Shape{2, 9, 7, bins}, Shape{1, 17, 31, bins}}) {
        Graph g(test::device(), test::graph_options());
        use_style(g, st);
        const TensorId x = g.input("x", s);
        const TensorId d = ops::soft_argmax(g, "disp", x, step);
        // The uncertainty: softmax over channels [0, 2) of a 4-channel info tensor, channel 0,
        // here taken from channels [5, 9) of the logits tensor as if it were the info tensor.
        const TensorId u = ops::softmax_pick(g, "unc", x, {5, 2}, 0);
        const TensorId u1 = ops::softmax_pick(g, "unc1", x, {5, 4}, 3);
        for (TensorId t : {d, u, u1}) g.mark_output(t);
        const auto xv = test::random_vector(s.numel(), 64, lg.lo, lg.hi);
        test::run_graph(g, {{x, xv}});
        std::vector<float> rd(s.pixels()), ru(s.pixels()), ru1(s.pixels());
        for (size_t p = 0; p < s.pixels(); ++p) {
          const auto e = softmax_ref(xv, p, s.c, 0, s.c);
          double acc = 0;
          for (int j = 0; j < bins; ++j) acc += e[j] * j * double(step);
          rd[p] = float(acc);
          ru[p] = float(softmax_ref(xv, p, s.c, 5, 2)[0]);
          ru1[p] = float(softmax_ref(xv, p, s.c, 5, 4)[3]);
        }
        const std::string tag =
            std::string(" ") + style_name(st) + " " + s.str() + " logits " + lg.what;
        // d in [0, 400]: a few float roundings of the 41-term sums.
        test::check_close(g.read(d), rd, 2e-5, 2e-6, "soft-argmax" + tag);
        test::check_close(g.read(u), ru, 1e-6, 1e-5, "softmax pick 0 of [5,7)" + tag);
        test::check_close(g.read(u1), ru1, 1e-6, 1e-5, "softmax pick 3 of [5,9)" + tag);
      }
}

TEST_CASE("softmax: picks and soft-argmaxes at every place in the pixel, both variants") {
  // softmax_pick_cpu loads ranges of up to 4 channels as the 4 channels from the range's start,
  // or the pixel's last 4 where that runs past it (x_ld >= 4), and gathers otherwise;
  // soft_argmax_cpu reads its last n % 4 bins as the range's last 4. Ranges at the pixel's start,
  // middle and end of pixels of 2 to 41 channels, ranges of 1 to 4 channels, bin counts of every
  // remainder; 37 pixels (two whole blocks of 16 and a cut one) and 32 (whole blocks only, the
  // last of them reading the buffer's last pixel: for Oclgrind's bounds checks).
  struct PickCase {
    int channels, offset, count, pick;
  };
  const PickCase picks[] = {{4, 0, 2, 0}, {4, 0, 2, 1},   {4, 2, 2, 1},   {4, 1, 3, 2},
                            {4, 0, 4, 3}, {41, 39, 2, 1}, {41, 38, 3, 0}, {6, 3, 3, 2},
                            {2, 0, 2, 0}, {3, 1, 2, 1},   {5, 0, 1, 0}};
  struct ArgmaxCase {
    int channels, offset, bins;
  };
  const ArgmaxCase argmaxes[] = {{41, 0, 41}, {44, 3, 41}, {8, 0, 6}, {7, 0, 7},
                                 {12, 1, 8},  {5, 0, 5},   {4, 1, 3}};
  for (KernelStyle st : {KernelStyle::CPU, KernelStyle::Tiled})
    for (const Logits& lg : kRanges)
      for (int pixels : {37, 32}) {
        for (const PickCase& pc : picks) {
          const Shape s{1, 1, pixels, pc.channels};
          Graph g(test::device(), test::graph_options());
          use_style(g, st);
          const TensorId x = g.input("x", s);
          const TensorId u = ops::softmax_pick(g, "unc", x, {pc.offset, pc.count}, pc.pick);
          g.mark_output(u);
          const auto xv = test::random_vector(s.numel(), 67, lg.lo, lg.hi);
          test::run_graph(g, {{x, xv}});
          std::vector<float> ru(s.pixels());
          for (size_t p = 0; p < s.pixels(); ++p)
            ru[p] = float(softmax_ref(xv, p, s.c, pc.offset, pc.count)[pc.pick]);
          test::check_close(g.read(u), ru, 1e-6, 1e-5,
                            std::string("softmax pick ") + std::to_string(pc.pick) + " of [" +
                                std::to_string(pc.offset) + "," +
                                std::to_string(pc.offset + pc.count) + ") of " +
                                std::to_string(pc.channels) + " " + style_name(st) + " logits " +
                                lg.what + ", " + std::to_string(pixels) + " pixels");
        }
        for (const ArgmaxCase& ac : argmaxes) {
          const Shape s{1, 1, pixels, ac.channels};
          Graph g(test::device(), test::graph_options());
          use_style(g, st);
          const TensorId x = g.input("x", s);
          const TensorId d = g.tensor("d", Shape{s.n, s.h, s.w, 1});
          ops::soft_argmax_into(g, "disp", x, {ac.offset, ac.bins}, 2.f, d, 0);
          g.mark_output(d);
          const auto xv = test::random_vector(s.numel(), 68, lg.lo, lg.hi);
          test::run_graph(g, {{x, xv}});
          std::vector<float> rd(s.pixels());
          for (size_t p = 0; p < s.pixels(); ++p) {
            const auto e = softmax_ref(xv, p, s.c, ac.offset, ac.bins);
            double acc = 0;
            for (int j = 0; j < ac.bins; ++j) acc += e[j] * j * 2.0;
            rd[p] = float(acc);
          }
          // Results up to 2 (bins - 1): a few float roundings of the sums.
          test::check_close(g.read(d), rd, 2e-5, 2e-6,
                            std::string("soft-argmax over [") + std::to_string(ac.offset) + "," +
                                std::to_string(ac.offset + ac.bins) + ") of " +
                                std::to_string(ac.channels) + " " + style_name(st) + " logits " +
                                lg.what + ", " + std::to_string(pixels) + " pixels");
        }
      }
}

TEST_CASE("softmax: soft-argmax over more bins than soft_argmax_cpu keeps between its passes") {
  // SOFT_ARGMAX_KEPT = 64 in kernels/softmax.cl: bins past it are gathered again in the second
  // pass. 80 bins over channels [3, 83) of 86; 35 pixels: two whole blocks of 16 and a cut one.
  // Beside it, a pick over 12 channels, past softmax_pick_cpu's PICK_KEPT = 8, and 41 bins at
  // channel 5 (soft_argmax_cpu's float4 loads off a 16-byte boundary, then one bin alone).
  const int bins = 80;
  const Shape s{1, 5, 7, 86};
  for (KernelStyle st : {KernelStyle::CPU, KernelStyle::Tiled})
    for (const Logits& lg : kRanges) {
      Graph g(test::device(), test::graph_options());
      use_style(g, st);
      const TensorId x = g.input("x", s);
      // Into channel 1 of a 3-channel tensor: the results land ld = 3 apart, the other channels
      // keep their values.
      const TensorId d = g.input("d", Shape{s.n, s.h, s.w, 3});
      ops::soft_argmax_into(g, "disp", x, {3, bins}, 2.5f, d, 1);
      const TensorId u = ops::softmax_pick(g, "unc", x, {3, 12}, 10);
      const TensorId d41 = g.tensor("d41", Shape{s.n, s.h, s.w, 1});
      ops::soft_argmax_into(g, "disp41", x, {5, 41}, 1.5f, d41, 0);
      g.mark_output(d);
      g.mark_output(u);
      g.mark_output(d41);
      const auto xv = test::random_vector(s.numel(), 65, lg.lo, lg.hi);
      auto rd = test::random_vector(s.pixels() * 3, 66);
      std::vector<float> ru(s.pixels()), r41(s.pixels());
      test::run_graph(g, {{x, xv}, {d, rd}});
      for (size_t p = 0; p < s.pixels(); ++p) {
        const auto e = softmax_ref(xv, p, s.c, 3, bins);
        double acc = 0;
        for (int j = 0; j < bins; ++j) acc += e[j] * j * 2.5;
        rd[p * 3 + 1] = float(acc);
        ru[p] = float(softmax_ref(xv, p, s.c, 3, 12)[10]);
        const auto e41 = softmax_ref(xv, p, s.c, 5, 41);
        double acc41 = 0;
        for (int j = 0; j < 41; ++j) acc41 += e41[j] * j * 1.5;
        r41[p] = float(acc41);
      }
      test::check_close(
          g.read(d), rd, 2e-5, 2e-6,
          std::string("soft-argmax 80 bins ") + style_name(st) + " logits " + lg.what);
      test::check_close(
          g.read(d41), r41, 2e-5, 2e-6,
          std::string("soft-argmax 41 bins at channel 5 ") + style_name(st) + " logits " + lg.what);
      test::check_close(
          g.read(u), ru, 1e-6, 1e-5,
          std::string("softmax pick 10 of [3,15) ") + style_name(st) + " logits " + lg.what);
    }
}
