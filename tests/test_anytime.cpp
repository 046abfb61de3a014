// Anytime inference and warm starts: the iteration callback, the budget rule with injected
// timings (no wall-clock assertions), and the warm start's input to the regression steps.
#include <cmath>

#include "host/image_io.hpp"
#include "host/ops/image.hpp"
#include "model/waft.hpp"
#include "tests/harness.hpp"

using namespace waft;

namespace {

const std::string kTiny = std::string(WAFT_TEST_DATA) + "/official-tiny-s";

std::shared_ptr<WaftModel> tiny_model(int iters) {
  LoadOptions lo;
  lo.config_path = kTiny + "/config.yaml";
  lo.overrides.iters = iters;
  return WaftModel::load(test::device(), kTiny + "/model.pth", lo);
}

}  // namespace

TEST_CASE("anytime: the budget rule") {
  CHECK(next_iteration_fits(100, 50, 0));     // no budget
  CHECK(next_iteration_fits(100, 50, 150));   // exactly fits
  CHECK(!next_iteration_fits(101, 50, 150));  // would exceed
  CHECK(!next_iteration_fits(0, 200, 150));
}

TEST_CASE("anytime: callback per iteration, stopping, and the budget with injected timings") {
  auto model = tiny_model(4);
  const RgbImage left = load_rgb(kTiny + "/in_53x75/left.png"),
                 right = load_rgb(kTiny + "/in_53x75/right.png");
  WaftGraph g(*model, left.height, left.width);
  const WaftOutputs full = g.run(left.data, right.data);
  REQUIRE(full.iter_disparity.size() == 4);

  // The callback sees every iteration's disparity; returning false after the second stops.
  std::vector<int> seen;
  AnytimeOptions cb;
  cb.on_iteration = [&](int t, const std::vector<float>& d) {
    seen.push_back(t);
    CHECK(d == full.iter_disparity[t]);
    return t < 1;
  };
  const WaftOutputs two = g.run_anytime(left.data, right.data, nullptr, cb);
  CHECK(seen == std::vector<int>{0, 1});
  CHECK(two.iterations == 2);
  CHECK(two.disparity == full.iter_disparity[1]);
  CHECK(two.uncertainty == full.iter_uncertainty[1]);

  // Injected clock: the encoder and classification take 500 ms, each iteration 100 ms.
  // Calls: start, then per iteration its start and end.
  for (auto [budget, expect] :
       {std::pair{650.0, 1}, std::pair{750.0, 2}, std::pair{900.0, 4}, std::pair{10.0, 1}}) {
    const double script[] = {0, 500, 600, 600, 700, 700, 800, 800, 900};
    size_t call = 0;
    AnytimeOptions b;
    b.budget_ms = budget;
    b.clock_ms = [&] { return script[std::min(call++, std::size(script) - 1)]; };
    const WaftOutputs r = g.run_anytime(left.data, right.data, nullptr, b);
    CHECK_MESSAGE(r.iterations == expect, "budget " << budget);
    CHECK(r.disparity == full.iter_disparity[expect - 1]);
  }
}

TEST_CASE("warm start: the regression steps get exactly the resized previous disparity") {
  auto model = tiny_model(2);
  const RgbImage left = load_rgb(kTiny + "/in_53x75/left.png"),
                 right = load_rgb(kTiny + "/in_53x75/right.png");
  const int H = left.height, W = left.width;
  WaftGraphOptions wo;
  wo.disp_init = true;
  wo.keep_intermediates = true;
  WaftGraph warm(*model, H, W, wo);
  // No classification kernels in a warm-started graph.
  for (size_t i = 0; i < warm.graph().nodes().size(); ++i) {
    CHECK(warm.node_stages()[i] != "classification");
    CHECK(warm.graph().nodes()[i].name.rfind("prop_", 0) != 0);
  }
  std::vector<float> init(size_t(H) * W);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) init[size_t(y) * W + x] = 5.f + 0.1f * x + 0.05f * y;
  const WaftOutputs out = warm.run(left.data, right.data, &init);
  CHECK(out.iterations == 2);
  // CPU reference: zero-pad as the 16-padder, bilinear (align_corners=True) to half size, x0.5.
  const ops::Padding p = ops::pad_to_multiple(H, W, 16);
  const int Hp = p.padded_h(H), Wp = p.padded_w(W), Hh = Hp / 2, Wh = Wp / 2;
  auto padded = [&](int y, int x) -> double {
    y -= p.top;
    x -= p.left;
    return (y < 0 || x < 0 || y >= H || x >= W) ? 0.0 : init[size_t(y) * W + x];
  };
  std::vector<float> want(size_t(Hh) * Wh);
  for (int i = 0; i < Hh; ++i)
    for (int j = 0; j < Wh; ++j) {
      const double sy = i * double(Hp - 1) / (Hh - 1), sx = j * double(Wp - 1) / (Wh - 1);
      const int y0 = int(sy), x0 = int(sx), y1 = std::min(y0 + 1, Hp - 1),
                x1 = std::min(x0 + 1, Wp - 1);
      const double fy = sy - y0, fx = sx - x0;
      const double v = (1 - fy) * ((1 - fx) * padded(y0, x0) + fx * padded(y0, x1)) +
                       fy * ((1 - fx) * padded(y1, x0) + fx * padded(y1, x1));
      want[size_t(i) * Wh + j] = float(0.5 * v);
    }
  test::check_close(warm.graph().read(warm.intermediate("disp_init_half")), want, 1e-5, 1e-6,
                    "warm start input");
  CHECK(warm.graph().read(warm.intermediate("iter0_disp_in")) ==
        warm.graph().read(warm.intermediate("disp_init_half")));
  CHECK_THROWS_AS(warm.run(left.data, right.data), Error);  // a warm graph needs disp_init
}
