// Tiled, scaled and hierarchical inference against the official inference() and
// heirarchical_inference() (float64 references made with ../shared/reference/official_tiled.py
// from the committed tiny-s fixture), and the exactness properties the blending must keep.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "host/image_io.hpp"
#include "host/npy.hpp"
#include "model/inference.hpp"
#include "tests/harness.hpp"

using namespace waft;
namespace fs = std::filesystem;

namespace {

const std::string kTiny = std::string(WAFT_TEST_DATA) + "/official-tiny-s";

std::shared_ptr<WaftModel> tiny_model() {
  static std::shared_ptr<WaftModel> m = [] {
    LoadOptions lo;
    lo.config_path = kTiny + "/config.yaml";
    return WaftModel::load(test::device(), kTiny + "/model.pth", lo);
  }();
  return m;
}

struct Mode {
  std::string name;
  int th, tw;
  std::vector<double> factors;
};

}  // namespace

TEST_CASE("inference: tile origins follow the official loop") {
  using V = std::vector<std::pair<int, int>>;
  // range(0, 96, 32) -> 0, 32, 64 -> starts 0, 32, 48.
  CHECK(tile_origins(96, 48) == V{{0, 1}, {32, 1}, {48, 1}});
  // range(0, 64, 48) -> 0, 48 -> starts 0, 0: the one tile counts twice.
  CHECK(tile_origins(64, 64) == V{{0, 2}});
  // range(0, 64, 16) with tile 32 -> 0, 16, 32, 32.
  CHECK(tile_origins(64, 32) == V{{0, 1}, {16, 1}, {32, 2}});
}

TEST_CASE("inference: tiled, scaled and hierarchical disparities match the official code") {
  std::ifstream cj(kTiny + "/checks.json");
  const auto checks = nlohmann::json::parse(cj);
  const Mode modes[] = {{"t32x48", 32, 48, {1.0}},      {"t48x64", 48, 64, {1.0}},
                        {"t64x96", 64, 96, {1.0}},      {"s0.5", 0, 0, {0.5}},
                        {"h0.5-1.0", 0, 0, {0.5, 1.0}}, {"h0.5-1.0_t48x64", 48, 64, {0.5, 1.0}}};
  int compared = 0;
  for (const std::string input : {"in_53x75", "in_64x96"}) {
    const std::string dir = kTiny + "/" + input;
    const RgbImage left = load_rgb(dir + "/left.png"), right = load_rgb(dir + "/right.png");
    const double f32 = checks["cases"][input]["f32_vs_f64_max_abs"]["disp_pred"].get<double>();
    for (const Mode& m : modes) {
      const std::string ref_path = dir + "/tiled_" + m.name + "_f64.npy";
      if (!fs::exists(ref_path)) continue;  // the official code fails on this input (MODEL.md)
      const NpyArray ref = read_npy(ref_path);
      if (ref.shape != std::vector<int64_t>{1, left.height, left.width}) {
        // 53x75 at 0.5: the official result is 52x74 (floor(size * f) / f), not defined at
        // the input size; our outputs are always the input size.
        MESSAGE(input << " " << m.name << ": official output " << ref.shape[1] << "x"
                      << ref.shape[2] << ", not compared");
        continue;
      }
      InferenceOptions o;
      o.tile_h = m.th;
      o.tile_w = m.tw;
      o.factors = m.factors;
      Inference inf(*tiny_model(), left.height, left.width, o);
      const WaftOutputs out = inf.run(left.data, right.data);
      double range = 0;
      for (float v : ref.data) range = std::max(range, double(std::fabs(v)));
      test::check_close(out.disparity, ref.data, 5 * f32 + 1e-4 * range, 0,
                        input + " " + m.name + " (" +
                            std::to_string(inf.tiles_per_level(inf.levels() - 1)) + " tiles)");
      ++compared;
    }
  }
  CHECK(compared >= 8);
}

TEST_CASE("inference: one tile covering the image equals the untiled forward") {
  const std::string dir = kTiny + "/in_64x96";
  const RgbImage left = load_rgb(dir + "/left.png"), right = load_rgb(dir + "/right.png");
  WaftGraph plain(*tiny_model(), 64, 96);
  const WaftOutputs a = plain.run(left.data, right.data);
  InferenceOptions o;
  o.tile_h = 64;
  o.tile_w = 96;
  o.all_iterations = true;
  Inference tiled(*tiny_model(), 64, 96, o);
  CHECK(tiled.tiles_per_level(0) == 1);
  const WaftOutputs b = tiled.run(left.data, right.data);
  // acc = v * w and weights = w: v * w / w is v up to one rounding of the product and quotient.
  test::check_close(b.disparity, a.disparity, 0, 4e-7, "tile == image: disparity");
  for (size_t t = 0; t < a.iter_info.size(); ++t)
    test::check_close(b.iter_info[t], a.iter_info[t], 1e-7, 4e-7,
                      "tile == image: info " + std::to_string(t));
  test::check_close(b.uncertainty, a.uncertainty, 1e-7, 4e-7, "tile == image: uncertainty");
  REQUIRE(b.iter_disparity.size() == 2);
  test::check_close(b.iter_disparity[0], a.iter_disparity[0], 0, 4e-7,
                    "tile == image: iteration 0");
  // By default only the last iteration is blended and returned.
  o.all_iterations = false;
  Inference last_only(*tiny_model(), 64, 96, o);
  const WaftOutputs c = last_only.run(left.data, right.data);
  CHECK(c.iter_disparity.size() == 1);
  CHECK(c.disparity == b.disparity);
}

TEST_CASE("inference: bad tiles and factors are refused") {
  auto m = tiny_model();
  for (auto [th, tw] : {std::pair{48, 50}, std::pair{16, 32}, std::pair{-16, 32}}) {
    InferenceOptions o;
    o.tile_h = th;
    o.tile_w = tw;
    CHECK_THROWS_AS(Inference(*m, 64, 96, o), Error);
  }
  for (const std::vector<double>& f : {std::vector<double>{0.0}, {1.5}, {1.0, 0.5}, {-0.5}}) {
    InferenceOptions o;
    o.factors = f;
    CHECK_THROWS_AS(Inference(*m, 64, 96, o), Error);
  }
}
