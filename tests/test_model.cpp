// End-to-end parity against the official code: checkpoints in the official format, inputs, and
// the float64 outputs and intermediates the official code computed (fixtures made by
// ../shared/reference/gen_fixtures.py). Our float32 run is compared with the float64 reference
// at a tolerance stated relative to the official float32 run's own distance from it
// (checks.json): within kFactor times that distance, plus a floor of kFloor times the
// reference's largest magnitude (for the values whose float32 distance is not recorded).
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "host/image_io.hpp"
#include "host/npy.hpp"
#include "host/ops/gemm.hpp"
#include "host/tuning.hpp"
#include "host/tuning_db.hpp"
#include "model/waft.hpp"
#include "tests/harness.hpp"

using namespace waft;
namespace fs = std::filesystem;

namespace {

constexpr double kFactor = 5;
constexpr double kFloor = 1e-4;

// (N, C, H, W) -> [N, H, W, C]; (1, 2, 3, H, W) -> [2, H, W, 3]; others are already ours.
std::vector<float> to_nhwc(const NpyArray& a) {
  std::vector<int64_t> s = a.shape;
  if (s.size() == 5) s = {s[0] * s[1], s[2], s[3], s[4]};
  if (s.size() != 4) return a.data;
  const int64_t N = s[0], C = s[1], H = s[2], W = s[3];
  std::vector<float> o(a.data.size());
  for (int64_t n = 0; n < N; ++n)
    for (int64_t c = 0; c < C; ++c)
      for (int64_t y = 0; y < H; ++y)
        for (int64_t x = 0; x < W; ++x)
          o[((n * H + y) * W + x) * C + c] = a.data[((n * C + c) * H + y) * W + x];
  return o;
}

double max_abs(const std::vector<float>& v) {
  double m = 0;
  for (float x : v) m = std::max(m, double(std::fabs(x)));
  return m;
}

// Runs every input folder of a fixture set and compares every reference we have a tensor for.
void check_fixture(const std::string& root) {
  auto dev = test::device();
  LoadOptions lo;
  lo.config_path = root + "/config.yaml";
  auto model = WaftModel::load(dev, root + "/model.pth", lo);
  std::ifstream cj(root + "/checks.json");
  const auto checks = nlohmann::json::parse(cj);
  std::vector<std::string> inputs;
  for (const auto& e : fs::directory_iterator(root))
    if (e.is_directory() && e.path().filename().string().rfind("in_", 0) == 0)
      inputs.push_back(e.path().filename().string());
  std::sort(inputs.begin(), inputs.end());
  REQUIRE(!inputs.empty());
  if (test::small_shapes()) {
    // The GPU simulator (scripts/test_oclgrind.sh): the smallest input only.
    auto pixels = [&](const std::string& in) {
      const RgbImage l = load_rgb(root + "/" + in + "/left.png");
      return size_t(l.height) * l.width;
    };
    std::sort(inputs.begin(), inputs.end(),
              [&](const std::string& a, const std::string& b) { return pixels(a) < pixels(b); });
    inputs.resize(1);
    MESSAGE("WAFT_TEST_SMALL: only " << root << "/" << inputs[0]);
  }
  for (const std::string& input : inputs) {
    const std::string dir = root + "/" + input;
    const RgbImage left = load_rgb(dir + "/left.png"), right = load_rgb(dir + "/right.png");
    WaftGraphOptions go;
    go.keep_intermediates = true;
    go.read_init_logits = true;
    WaftGraph graph(*model, left.height, left.width, go);
    const WaftOutputs out = graph.run(left.data, right.data);
    const auto& cases = checks["cases"][input];
    auto f32_error = [&](const std::string& n) {
      for (const char* k : {"f32_vs_f64_max_abs", "f32_vs_f64_intermediate_max_abs"})
        if (cases.contains(k) && cases[k].contains(n)) return cases[k][n].get<double>();
      return 0.0;
    };
    auto compare = [&](const std::string& n, const std::vector<float>& got) {
      const auto ref = to_nhwc(read_npy(dir + "/" + n + "_f64.npy"));
      const double tol = kFactor * f32_error(n) + kFloor * max_abs(ref);
      test::check_close(got, ref, tol, 0, root.substr(root.rfind('/') + 1) + " " + input + " " + n);
    };
    int compared = 0;
    for (const auto& e : fs::directory_iterator(dir)) {
      const std::string f = e.path().filename().string();
      if (f.size() < 9 || f.compare(f.size() - 8, 8, "_f64.npy") != 0) continue;
      const std::string n = f.substr(0, f.size() - 8);
      if (n == "disp_pred")
        compare(n, out.disparity);
      else if (n.rfind("tiled_", 0) == 0)
        continue;  // inference()/heirarchical_inference() references: test_inference.cpp
      else if (n == "init")
        compare(n, out.init_logits);
      else if (n.rfind("delta_disp_preds_", 0) == 0)
        compare(n, out.iter_disparity.at(std::stoul(n.substr(17))));
      else if (n.rfind("delta_info_preds_", 0) == 0)
        compare(n, out.iter_info.at(std::stoul(n.substr(17))));
      else {
        const TensorId t = graph.intermediate(n);
        REQUIRE_MESSAGE(t != kNoTensor, "no tensor for reference " << n);
        compare(n, graph.graph().read(t));
      }
      ++compared;
    }
    CHECK(compared >= 15);
    // Uncertainty per iteration = softmax(info[0:2])[0] of that iteration's upsampled info.
    REQUIRE(out.iter_uncertainty.size() == out.iter_info.size());
    for (size_t t = 0; t < out.iter_info.size(); ++t) {
      std::vector<float> want(out.iter_uncertainty[t].size());
      for (size_t p = 0; p < want.size(); ++p) {
        const double a = out.iter_info[t][4 * p], b = out.iter_info[t][4 * p + 1];
        want[p] = float(1.0 / (1.0 + std::exp(b - a)));
      }
      test::check_close(out.iter_uncertainty[t], want, 1e-6, 1e-5,
                        input + " uncertainty " + std::to_string(t));
    }
    CHECK(out.uncertainty == out.iter_uncertainty.back());
    CHECK(out.iter_disparity.size() == size_t(model->config().iters));
  }
}

// Half storage (--precision f16) against the same float64 references. The bar is the official
// code's own run with every tensor stored in half and every op computed in float32 (mode
// f16_half_emulated of bench/official_lowp.py, recorded per input in `lowp`): the disparities
// (final and per iteration) may be test::kHalfMeanFactor times as far from float64 as it in mean
// absolute error, test::kHalfMaxFactor in largest (tests/harness.hpp says why). (The official
// bf16 autocast, what its demo runs on a GPU, lands 4-7 times farther still.)

void check_fixture_half(const std::string& root, const std::string& lowp_path) {
  std::ifstream lj(lowp_path);
  REQUIRE_MESSAGE(lj.good(), "cannot read " << lowp_path);
  const auto lowp = nlohmann::json::parse(lj);
  auto model = WaftModel::load(test::device(), root + "/model.pth", [&] {
    LoadOptions lo;
    lo.config_path = root + "/config.yaml";
    return lo;
  }());
  model->set_storage(DType::F16);
  int inputs = 0;
  for (const auto& [input, modes] : lowp["cases"].items()) {
    const std::string dir = root + "/" + input;
    if (test::small_shapes() && inputs > 0) break;
    ++inputs;
    const RgbImage left = load_rgb(dir + "/left.png"), right = load_rgb(dir + "/right.png");
    WaftGraph graph(*model, left.height, left.width);
    const WaftOutputs out = graph.run(left.data, right.data);
    const auto& bar = modes.at("f16_half_emulated");
    auto compare = [&](const std::string& n, const std::vector<float>& got) {
      const auto ref = read_npy(dir + "/" + n + "_f64.npy").data;
      REQUIRE(got.size() == ref.size());
      double max_abs = 0, mean_abs = 0;
      for (size_t i = 0; i < got.size(); ++i) {
        const double e = std::fabs(double(got[i]) - ref[i]);
        max_abs = std::max(max_abs, std::isnan(e) ? INFINITY : e);
        mean_abs += e;
      }
      mean_abs /= double(got.size());
      const double bar_max = bar.at(n).at("max_abs").get<double>();
      const double bar_mean = bar.at(n).at("mean_abs").get<double>();
      MESSAGE(input << " " << n << " f16 storage: max abs err " << max_abs << " (official half "
                    << bar_max << "), mean " << mean_abs << " (official half " << bar_mean << ")");
      CHECK(max_abs <= test::kHalfMaxFactor * bar_max);
      CHECK(mean_abs <= test::kHalfMeanFactor * bar_mean);
    };
    compare("disp_pred", out.disparity);
    for (size_t t = 0; t < out.iter_disparity.size(); ++t)
      compare("delta_disp_preds_" + std::to_string(t), out.iter_disparity[t]);
  }
  CHECK(inputs > 0);
}

}  // namespace

TEST_CASE("model: official tiny-s (committed) end to end against float64") {
  check_fixture(test::data_dir() + "/official-tiny-s");
}

TEST_CASE("model: official tiny-a (Middlebury crops, ../shared) end to end against float64") {
  const std::string root = std::string(WAFT_SHARED_DIR) + "/fixtures/official-tiny-a";
  if (!fs::exists(root + "/model.pth")) {
    MESSAGE("skipped: " << root << " is absent");
    return;
  }
  check_fixture(root);
}

TEST_CASE("model: official tiny-s with half storage against float64 and the official half run") {
  const std::string root = test::data_dir() + "/official-tiny-s";
  check_fixture_half(root, root + "/lowp.json");
}

TEST_CASE("model: official tiny-a with half storage (Middlebury crops, ../shared)") {
  const std::string root = std::string(WAFT_SHARED_DIR) + "/fixtures/official-tiny-a";
  if (!fs::exists(root + "/model.pth")) {
    MESSAGE("skipped: " << root << " is absent");
    return;
  }
  // The official half run's errors on these crops (numbers only; the crops stay in ../shared).
  check_fixture_half(root, test::data_dir() + "/official-tiny-a-lowp.json");
}

TEST_CASE("model: every GELU layer's GEMM takes the tile tuned with its GELU") {
  // The activation is part of a layer's weights (ops::LinearWeights::act): model/waft.cpp names
  // it where it uploads them, and the tile is chosen there for it. Every MLP of the network is
  // fc1 -> GELU -> fc2 and nothing else applies a GELU (../shared/MODEL.md), so the GEMMs named
  // *.fc1 and only those must apply one. The tiny-s model's graph is described twice on a
  // device whose choices stay in memory: first with the heuristics (WAFT_TUNE=off), to list its
  // CPU GEMMs; then with a stored choice for each GELU GEMM's key that is not the heuristic,
  // and the heuristic for every other key. Each GELU GEMM must take the stored tile.
  if (tune_mode() == TuneMode::Off) {
    MESSAGE("WAFT_TUNE=off: the heuristic serves every layer; nothing to route");
    return;
  }
  auto dev = test::device_with_memory_tuning();
  if (dev->tuning().gemm != KernelStyle::CPU) {
    MESSAGE("the device runs the tiled GEMM: no CPU micro-tile to choose");
    return;
  }
  const std::string root = test::data_dir() + "/official-tiny-s";
  LoadOptions lo;
  lo.config_path = root + "/config.yaml";
  WaftGraphOptions describe;
  describe.compile = false;
  struct Gemm {
    int n, k;
    bool gelu;
  };
  const auto gemms_of = [](WaftGraph& wg) {
    std::vector<std::pair<Gemm, std::string>> out;  // with the node's build options
    for (const NodeDesc& node : wg.graph().nodes())
      if (node.kernel == "gemm_cpu") {
        const bool gelu = ops::epilogue_act(node.args.at(16).i) == ops::Act::Gelu;
        const bool fc1 =
            node.name.size() > 4 && node.name.compare(node.name.size() - 4, 4, ".fc1") == 0;
        CAPTURE(node.name);
        CHECK(gelu == fc1);
        out.push_back({{node.args.at(1).i, node.args.at(2).i, gelu}, node.options});
      }
    return out;
  };
  std::vector<std::pair<Gemm, std::string>> first;
  {
    const test::ScopedEnv heuristic("WAFT_TUNE", "off");
    auto model = WaftModel::load(dev, root + "/model.pth", lo);
    WaftGraph wg(*model, 64, 96, describe);
    first = gemms_of(wg);
  }
  const Tuning& tu = dev->tuning();
  int gelu_layers = 0;
  std::map<std::string, GemmTile> stored;
  for (const auto& [gm, options] : first) {
    const std::string key =
        ops::gemm_tuning_key(gm.n, gm.k, gm.gelu ? ops::Act::Gelu : ops::Act::None);
    const GemmTile heuristic = tu.gemm_cpu_heuristic(gm.n);
    GemmTile t = heuristic;
    if (gm.gelu) {
      ++gelu_layers;
      for (const GemmTile& c : tu.gemm_cpu_candidates())
        if (!(c == heuristic)) {
          t = c;
          break;
        }
    }
    stored[key] = t;
    dev->tuning_db().store("gemm", key,
                           {{"rows", t.rows},
                            {"col_vectors", t.col_vectors},
                            {"heuristic", tu.heuristic_name("gemm", key)}});
  }
  REQUIRE(gelu_layers > 0);
  auto model = WaftModel::load(dev, root + "/model.pth", lo);
  WaftGraph wg(*model, 64, 96, describe);
  const auto second = gemms_of(wg);
  REQUIRE(second.size() == first.size());
  for (const auto& [gm, options] : second) {
    if (!gm.gelu) continue;
    const GemmTile t = stored.at(ops::gemm_tuning_key(gm.n, gm.k, ops::Act::Gelu));
    CAPTURE(options);
    CHECK(options.find("-DRM=" + std::to_string(t.rows) + " ") != std::string::npos);
    CHECK(options.find("-DCB=" + std::to_string(t.col_vectors)) != std::string::npos);
  }
}
