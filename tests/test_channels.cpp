// kernels/channels.cl (both variants) against plain loops: copies into channel offsets, slices
// and concatenation.
#include "host/ops/channels.hpp"
#include "tests/harness.hpp"

using namespace waft;

TEST_CASE("channels: copy into an offset, slice, concat, both variants") {
  for (KernelStyle st : {KernelStyle::CPU, KernelStyle::Tiled})
    for (Shape s :
         {Shape{1, 1, 1, 1}, Shape{2, 5, 7, 3}, Shape{1, 9, 11, 48}, Shape{1, 4, 3, 41}}) {
      Graph g(test::device(), test::graph_options());
      Tuning t = g.tuning();
      t.conv = st;
      g.set_tuning(t);
      Shape ws = s;
      ws.c = 2 * s.c + 5;
      const TensorId a = g.input("a", s), wide = g.input("wide", ws);
      // a -> channels [3, 3 + C) of wide (the rest keeps its values)
      ops::copy_channels(g, "copy", a, {}, wide, 3);
      // the last half (rounded up) of a's channels
      const int off = s.c / 2, cnt = s.c - s.c / 2;
      const TensorId sl = ops::slice_channels(g, "slice", a, off, cnt);
      const TensorId cat = ops::concat_channels(g, "cat", {a, sl, a});
      for (TensorId x : {wide, sl, cat}) g.mark_output(x);
      const auto av = test::random_vector(s.numel(), 91);
      auto rw = test::random_vector(ws.numel(), 92);
      test::run_graph(g, {{a, av}, {wide, rw}});
      std::vector<float> rs(s.pixels() * cnt), rc;
      for (size_t p = 0; p < s.pixels(); ++p) {
        for (int c = 0; c < s.c; ++c) rw[p * ws.c + 3 + c] = av[p * s.c + c];
        for (int c = 0; c < cnt; ++c) rs[p * cnt + c] = av[p * s.c + off + c];
        for (int c = 0; c < s.c; ++c) rc.push_back(av[p * s.c + c]);
        for (int c = 0; c < cnt; ++c) rc.push_back(av[p * s.c + off + c]);
        for (int c = 0; c < s.c; ++c) rc.push_back(av[p * s.c + c]);
      }
      const std::string tag = std::string(" ") + style_name(st) + " " + s.str();
      test::check_close(g.read(wide), rw, 0, 0, "copy into offset 3" + tag);
      test::check_close(g.read(sl), rs, 0, 0, "slice" + tag);
      test::check_close(g.read(cat), rc, 0, 0, "concat [a, slice, a]" + tag);
    }
}

TEST_CASE("channels: ranges that do not fit are refused") {
  Graph g(test::device(), test::graph_options());
  const TensorId a = g.input("a", Shape{1, 2, 2, 4}), b = g.input("b", Shape{1, 2, 2, 6});
  const TensorId c = g.input("c", Shape{1, 2, 3, 6});
  CHECK_THROWS_AS(ops::copy_channels(g, "x1", a, {}, b, 3), Error);      // 3 + 4 > 6
  CHECK_THROWS_AS(ops::copy_channels(g, "x2", a, {2, 3}, b, 0), Error);  // 2 + 3 > 4
  CHECK_THROWS_AS(ops::copy_channels(g, "x3", a, {}, c, 0), Error);      // pixels differ
  CHECK_THROWS_AS(ops::slice_channels(g, "x4", a, 4, 1), Error);
  CHECK_NOTHROW(ops::copy_channels(g, "ok", a, {1, 3}, b, 3));
}
