// kernels/image.cl against plain loops: normalisation and padding, cropping, zero-padding.
#include "host/ops/image.hpp"
#include "tests/harness.hpp"

using namespace waft;

namespace {

void set_style(Graph& g, KernelStyle s) {
  Tuning t = g.tuning();
  t.conv = s;
  g.set_tuning(t);
}

// The official normalisation (float32 mean/std constants) then padding with 0, into batch item
// n * stride + off of ref [*, Hp, Wp, 3].
void normalize_pad_ref(const std::vector<float>& rgb, const Shape& s, const ops::Padding& p,
                       std::vector<float>& ref, int off, int stride) {
  const float mean[3] = {0.485f, 0.456f, 0.406f}, sd[3] = {0.229f, 0.224f, 0.225f};
  const int hp = p.padded_h(s.h), wp = p.padded_w(s.w);
  for (int n = 0; n < s.n; ++n)
    for (int y = 0; y < hp; ++y)
      for (int x = 0; x < wp; ++x)
        for (int c = 0; c < 3; ++c) {
          const int iy = y - p.top, ix = x - p.left;
          double v = 0;
          if (iy >= 0 && iy < s.h && ix >= 0 && ix < s.w)
            v = (rgb[((size_t(n) * s.h + iy) * s.w + ix) * 3 + c] / 255.0 - mean[c]) / sd[c];
          ref[((size_t(n * stride + off) * hp + y) * wp + x) * 3 + c] = float(v);
        }
}

}  // namespace

TEST_CASE("image: the 16-padder split") {
  const ops::Padding a = ops::pad_to_multiple(85, 117);
  CHECK(a.top == 5);
  CHECK(a.bottom == 6);
  CHECK(a.left == 5);
  CHECK(a.right == 6);
  CHECK(a.padded_h(85) == 96);
  CHECK(a.padded_w(117) == 128);
  const ops::Padding b = ops::pad_to_multiple(96, 128);
  CHECK(b.top + b.bottom + b.left + b.right == 0);
  const ops::Padding c = ops::pad_to_multiple(1, 17);  // 15 and 15: floor share first
  CHECK(c.top == 7);
  CHECK(c.bottom == 8);
  CHECK(c.left == 7);
  CHECK(c.right == 8);
}

TEST_CASE("image: normalise and pad, interleaved into the encoder batch over stale data") {
  // Both variants; for the CPU one's runs of 16 pixels: all inside (32x48), inside and meeting
  // the left or right padding (16x40: left 4, right 4; 85x117), smaller than a run (5x3), and a
  // last run shorter than 16 (5x18 padded by hand to 6x21: 2 pixels inside, 3 of padding).
  const std::pair<Shape, ops::Padding> cases[] = {{Shape{1, 85, 117, 3}, {}},
                                                  {Shape{1, 32, 48, 3}, {}},
                                                  {Shape{1, 16, 40, 3}, {}},
                                                  {Shape{2, 5, 3, 3}, {}},
                                                  {Shape{1, 5, 18, 3}, {1, 0, 0, 3}}};
  for (KernelStyle st : {KernelStyle::CPU, KernelStyle::Tiled})
    for (const auto& [s, by_hand] : cases) {
      INFO(style_name(st), " ", s.str());
      const bool hand = by_hand.top + by_hand.bottom + by_hand.left + by_hand.right > 0;
      const ops::Padding p = hand ? by_hand : ops::pad_to_multiple(s.h, s.w);
      Graph g(test::device(), test::graph_options());
      set_style(g, st);
      const TensorId left = g.input("left", s), right = g.input("right", s);
      // The batch [b0-left, b0-right, b1-left, ...], prefilled with garbage: the kernel must
      // write the padding zeros itself.
      const TensorId batch = g.input("batch", Shape{2 * s.n, p.padded_h(s.h), p.padded_w(s.w), 3});
      ops::normalize_pad_into(g, "norm.left", left, p, batch, 0, 2);
      ops::normalize_pad_into(g, "norm.right", right, p, batch, 1, 2);
      const TensorId single = ops::normalize_pad(g, "norm", left, p);
      g.mark_output(batch);
      g.mark_output(single);
      const auto lv = test::random_vector(s.numel(), 81, 0.f, 255.f);
      const auto rv = test::random_vector(s.numel(), 82, 0.f, 255.f);
      const auto stale = test::random_vector(g.shape(batch).numel(), 83, 1e3f, 2e3f);
      test::run_graph(g, {{left, lv}, {right, rv}, {batch, stale}});
      std::vector<float> ref(g.shape(batch).numel()), ref1(g.shape(single).numel());
      normalize_pad_ref(lv, s, p, ref, 0, 2);
      normalize_pad_ref(rv, s, p, ref, 1, 2);
      normalize_pad_ref(lv, s, p, ref1, 0, 1);
      // Values up to ~2.6 after two float roundings and a division.
      test::check_close(g.read(batch), ref, 1e-6, 1e-6, "normalize_pad interleaved " + s.str());
      test::check_close(g.read(single), ref1, 1e-6, 1e-6, "normalize_pad " + s.str());
    }
}

TEST_CASE("image: unpad/crop and zero-pad, both variants") {
  for (KernelStyle st : {KernelStyle::CPU, KernelStyle::Tiled})
    for (int c : {1, 4, 41, 48}) {
      const ops::Padding p = ops::pad_to_multiple(85, 117);
      const Shape ps{2, 96, 128, c};
      if (test::skip_large(double(ps.numel()), "unpad/crop " + ps.str())) continue;
      const Shape fs{1, 7, 5, c};
      const ops::Padding q{2, 0, 3, 1};  // arbitrary sides
      Graph g(test::device(), test::graph_options());
      set_style(g, st);
      const TensorId padded = g.input("padded", ps), f = g.input("f", fs);
      const TensorId un = ops::unpad(g, "unpad", padded, p);
      const TensorId cr = ops::crop(g, "crop", padded, 90, 0, 6, 128);  // bottom rows, full width
      const TensorId zp = ops::zero_pad(g, "pad", f, q);
      for (TensorId t : {un, cr, zp}) g.mark_output(t);
      const auto pv = test::random_vector(ps.numel(), 84);
      const auto fv = test::random_vector(fs.numel(), 85);
      test::run_graph(g, {{padded, pv}, {f, fv}});
      CHECK(g.shape(un) == Shape{2, 85, 117, c});
      CHECK(g.shape(zp) == Shape{1, 9, 9, c});
      std::vector<float> ru(g.shape(un).numel()), rc(g.shape(cr).numel()),
          rz(g.shape(zp).numel(), 0.f);
      for (int n = 0; n < 2; ++n)
        for (int y = 0; y < 85; ++y)
          for (int x = 0; x < 117; ++x)
            for (int k = 0; k < c; ++k)
              ru[((size_t(n) * 85 + y) * 117 + x) * c + k] =
                  pv[((size_t(n) * 96 + y + 5) * 128 + x + 5) * c + k];
      for (int n = 0; n < 2; ++n)
        for (int y = 0; y < 6; ++y)
          for (int x = 0; x < 128; ++x)
            for (int k = 0; k < c; ++k)
              rc[((size_t(n) * 6 + y) * 128 + x) * c + k] =
                  pv[((size_t(n) * 96 + y + 90) * 128 + x) * c + k];
      for (int y = 0; y < 7; ++y)
        for (int x = 0; x < 5; ++x)
          for (int k = 0; k < c; ++k)
            rz[((size_t(y) + 2) * 9 + x + 3) * c + k] = fv[(size_t(y) * 5 + x) * c + k];
      const std::string tag = std::string(" ") + style_name(st) + " C=" + std::to_string(c);
      test::check_close(g.read(un), ru, 0, 0, "unpad 96x128 -> 85x117" + tag);
      test::check_close(g.read(cr), rc, 0, 0, "crop rows 90..96" + tag);
      test::check_close(g.read(zp), rz, 0, 0, "zero_pad 7x5 (2,0,3,1)" + tag);
    }
}
