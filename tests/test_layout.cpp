// kernels/layout.cl: strided copies and token assembly against plain loops.
#include "host/ops/layout.hpp"
#include "tests/harness.hpp"

using namespace waft;

TEST_CASE("layout: copy3d drops the class token and lays batches side by side on channels") {
  // Both variants; the CPU one's blocks of 16 tokens whole and cut (35 tokens copied: 2 x 16 +
  // 3), and its 16-, 4- and 1-channel pieces.
  for (KernelStyle st : {KernelStyle::CPU, KernelStyle::Tiled})
    for (auto [N, h, w, C] : {std::tuple{2, 3, 5, 64}, std::tuple{2, 1, 1, 7},
                              std::tuple{2, 4, 6, 384}, std::tuple{2, 5, 7, 23}}) {
      Graph g(test::device(), test::graph_options());
      Tuning tu = g.tuning();
      tu.conv = st;
      g.set_tuning(tu);
      const int T = 1 + h * w;
      const TensorId tok = g.input("tok", Shape{N, 1, T, C});
      const TensorId fm = g.tensor("fm", Shape{N, h, w, C});
      const TensorId side = g.tensor("side", Shape{1, h, w, N * C});
      ops::copy3d(g, "drop_cls", tok, {C, T * C, C}, fm, {0, h * w * C, C}, N, h * w, C);
      ops::copy3d(g, "side", tok, {C, T * C, C}, side, {0, C, N * C}, N, h * w, C);
      g.mark_output(fm);
      g.mark_output(side);
      const auto tv = test::random_vector(size_t(N) * T * C, 51);
      test::run_graph(g, {{tok, tv}});
      std::vector<float> want_fm(size_t(N) * h * w * C), want_side(want_fm.size());
      for (int n = 0; n < N; ++n)
        for (int t = 0; t < h * w; ++t)
          for (int c = 0; c < C; ++c) {
            const float v = tv[(size_t(n) * T + 1 + t) * C + c];
            want_fm[(size_t(n) * h * w + t) * C + c] = v;
            want_side[size_t(t) * N * C + n * C + c] = v;
          }
      const std::string tag = std::string(" ") + style_name(st) + " N" + std::to_string(N) + " T" +
                              std::to_string(T) + " C" + std::to_string(C);
      test::check_close(g.read(fm), want_fm, 0, 0, "copy3d drop cls" + tag);
      test::check_close(g.read(side), want_side, 0, 0, "copy3d batch->channels" + tag);
    }
}

TEST_CASE("layout: assemble_tokens puts the class token first and adds the positional embedding") {
  Graph g(test::device(), test::graph_options());
  const int N = 2, h = 3, w = 4, C = 20, T = 1 + h * w;
  const TensorId cls = g.input("cls", Shape{1, 1, 1, C});
  const TensorId patch = g.input("patch", Shape{N, h, w, C});
  const TensorId pos = g.input("pos", Shape{1, 1, T, C});
  const TensorId out = ops::assemble_tokens(g, "tokens", cls, patch, pos);
  g.mark_output(out);
  const auto cv = test::random_vector(C, 61), pv = test::random_vector(size_t(N) * h * w * C, 62),
             qv = test::random_vector(size_t(T) * C, 63);
  test::run_graph(g, {{cls, cv}, {patch, pv}, {pos, qv}});
  std::vector<float> want(size_t(N) * T * C);
  for (int n = 0; n < N; ++n)
    for (int t = 0; t < T; ++t)
      for (int c = 0; c < C; ++c)
        want[(size_t(n) * T + t) * C + c] =
            (t == 0 ? cv[c] : pv[(size_t(n) * h * w + t - 1) * C + c]) + qv[size_t(t) * C + c];
  test::check_close(g.read(out), want, 0, 0, "assemble_tokens");
  CHECK_THROWS_AS(ops::assemble_tokens(g, "bad", patch, patch, pos), Error);
}
