// kernels/tiling.cl: crop and blend at a host-written origin, weight normalisation, against loops.
#include <cmath>

#include "host/ops/tiling.hpp"
#include "tests/harness.hpp"

using namespace waft;

TEST_CASE("tiling: crop_at, blend_at and divide_by replayed at two origins") {
  const int H = 9, W = 13, th = 5, tw = 6, C = 3;
  Graph g(test::device(), test::graph_options());
  const TensorId src = g.input("src", Shape{1, H, W, C});
  const TensorId org = g.input("origin", Shape{1, 1, 1, 3}, DType::F32);
  const TensorId tile = g.tensor("tile", Shape{1, th, tw, C});
  const TensorId acc = g.input("acc", Shape{1, H, W, C}, DType::F32);
  const TensorId wsum = g.input("wsum", Shape{1, H, W, 1}, DType::F32);
  const TensorId win = g.constant("win", Shape{1, th, tw, 1}, ops::gaussian_window(th, tw));
  ops::crop_at(g, "crop", src, org, tile);
  ops::blend_at(g, "blend", tile, win, org, acc);
  const TensorId ones =
      g.constant("ones", Shape{1, th, tw, 1}, std::vector<float>(size_t(th) * tw, 1.f));
  ops::blend_at(g, "weights", win, ones, org, wsum);
  g.mark_output(acc);
  g.mark_output(wsum);
  g.compile();  // its buffers exist from here on
  Graph fin(test::device(), test::graph_options());
  CHECK_THROWS_AS(fin.external("null", Shape{1, 1, 1, 1}, cl::Buffer()), Error);
  const TensorId facc = fin.external("acc", Shape{1, H, W, C}, g.desc(acc).buffer, DType::F32);
  const TensorId fw = fin.external("wsum", Shape{1, H, W, 1}, g.desc(wsum).buffer, DType::F32);
  const TensorId fout = ops::divide_by(fin, "divide", facc, fw);
  fin.mark_output(fout);
  // The accumulators must be F32 (kernels/tiling.cl declares them float): a storage-typed one is
  // refused when the graph compiles, not read as the wrong type.
  {
    Graph bad(test::device(), test::graph_options());
    const TensorId x = bad.input("x", Shape{1, H, W, C}, DType::F16);
    ops::divide_by(bad, "divide", x, bad.input("w", Shape{1, H, W, 1}, DType::F32));
    CHECK_THROWS_WITH_AS(bad.compile(), doctest::Contains("is a f32 tensor"), Error);
  }
  fin.compile();
  const auto sv = test::random_vector(size_t(H) * W * C, 71);
  g.write(src, sv);
  g.write(acc, std::vector<float>(size_t(H) * W * C, 0.f));
  g.write(wsum, std::vector<float>(size_t(H) * W, 1e-30f));
  // Overlapping tiles, the second at the far corner and counted twice.
  const int origins[2][3] = {{0, 0, 1}, {4, 7, 2}};
  for (const auto& o : origins) {
    g.write(org, {float(o[0]), float(o[1]), float(o[2])});
    g.run();
  }
  fin.run();
  // Reference: each tile copies src; blended and normalised, covered pixels give src back.
  const auto win_h = ops::gaussian_window(th, tw);
  std::vector<double> a(size_t(H) * W * C, 0), ws(size_t(H) * W, 1e-30);
  for (const auto& o : origins)
    for (int y = 0; y < th; ++y)
      for (int x = 0; x < tw; ++x) {
        const size_t p = size_t(o[0] + y) * W + o[1] + x;
        ws[p] += o[2] * win_h[size_t(y) * tw + x];
        for (int c = 0; c < C; ++c)
          a[p * C + c] += o[2] * sv[p * C + c] * win_h[size_t(y) * tw + x];
      }
  std::vector<float> want(a.size());
  for (size_t p = 0; p < ws.size(); ++p)
    for (int c = 0; c < C; ++c) want[p * C + c] = float(a[p * C + c] / ws[p]);
  test::check_close(fin.read(fout), want, 1e-6, 1e-5, "tiling crop+blend+divide");
  // The window: 1 at the centre of an odd tile, exp(-1/2 * ((y-cy)/sy)^2 ...) elsewhere.
  const auto w7 = ops::gaussian_window(7, 9);
  CHECK(w7[3 * 9 + 4] == doctest::Approx(1.0));
  CHECK(w7[0] == doctest::Approx(std::exp(-(9.0 / (2 * 3.0625) + 16.0 / (2 * 5.0625)))));
}
