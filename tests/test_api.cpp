// The public API: the C++ Engine reproduces the official disparity of the tiny fixture, the C
// API gives the same bytes, engines are reused across sizes, warm starts and iteration budgets
// work, and every failure at the C boundary is a status with a message (never an exception).
#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "host/npy.hpp"
#include "tests/harness.hpp"
#include "waft/stereo.h"
#include "waft/stereo.hpp"

using namespace waft::stereo;
namespace fs = std::filesystem;

namespace {

const std::string kRoot = std::string(WAFT_TEST_DATA) + "/official-tiny-s";

ModelOptions tiny_options() {
  ModelOptions o;
  o.config = kRoot + "/config.yaml";
  return o;
}

// Largest |a - b| and the official float32 tolerance of this fixture case.
double max_diff(const std::vector<float>& a, const std::vector<float>& b) {
  REQUIRE(a.size() == b.size());
  double m = 0;
  for (size_t i = 0; i < a.size(); ++i) m = std::max(m, std::fabs(double(a[i]) - b[i]));
  return m;
}

double tolerance(const std::string& input, const std::vector<float>& ref) {
  std::ifstream cj(kRoot + "/checks.json");
  const auto checks = nlohmann::json::parse(cj);
  double range = 0;
  for (float v : ref) range = std::max(range, std::fabs(double(v)));
  return 5 * checks["cases"][input]["f32_vs_f64_max_abs"]["disp_pred"].get<double>() + 1e-4 * range;
}

}  // namespace

TEST_CASE("api: Model and Engine reproduce the official disparity; sizes change; C API agrees") {
  const Model model = Model::load(kRoot + "/model.pth", tiny_options());
  CHECK(model.iterations() == 2);
  CHECK(model.format() == "pth");
  CHECK(model.lora_modules_merged() > 0);
  Engine engine(model);
  CHECK(!engine.device().name.empty());
  for (const std::string input : {"in_64x96", "in_53x75", "in_64x96"}) {
    const Image l = load_image(kRoot + "/" + input + "/left.png");
    const Image r = load_image(kRoot + "/" + input + "/right.png");
    const Result res = engine.run(l, r);
    REQUIRE(res.height == l.height);
    REQUIRE(res.width == l.width);
    const waft::NpyArray ref = waft::read_npy(kRoot + "/" + input + "/disp_pred_f64.npy");
    const double err = max_diff(res.disparity, ref.data), tol = tolerance(input, ref.data);
    MESSAGE("api " << input << ": max error " << err << " px (tolerance " << tol << ")");
    CHECK(err <= tol);
    CHECK(res.iterations_run == 2);
    CHECK(res.iterations.size() == 2);
    CHECK(res.uncertainty.size() == res.disparity.size());
    CHECK(res.stages.size() >= 4);  // encoder, classification, iteration 1, 2, output
  }

  SUBCASE("the C API gives the same bytes as the C++ API") {
    const Image l = load_image(kRoot + "/in_64x96/left.png");
    const Image r = load_image(kRoot + "/in_64x96/right.png");
    const Result want = engine.run(l, r);
    waft_model* m = nullptr;
    REQUIRE(waft_model_load((kRoot + "/model.pth").c_str(), (kRoot + "/config.yaml").c_str(), &m) ==
            WAFT_OK);
    CHECK(waft_model_iterations(m) == 2);
    waft_engine* e = nullptr;
    REQUIRE(waft_engine_create(m, nullptr, &e) == WAFT_OK);
    waft_image *li = nullptr, *ri = nullptr;
    REQUIRE(waft_image_load((kRoot + "/in_64x96/left.png").c_str(), &li) == WAFT_OK);
    REQUIRE(waft_image_from_rgb(r.rgb.data(), r.height, r.width, &ri) == WAFT_OK);
    waft_result* res = nullptr;
    REQUIRE(waft_engine_run(e, li, ri, &res) == WAFT_OK);
    REQUIRE(waft_result_height(res) == want.height);
    REQUIRE(waft_result_width(res) == want.width);
    const float* d = waft_result_disparity(res);
    CHECK(std::vector<float>(d, d + want.disparity.size()) == want.disparity);
    CHECK(waft_result_iterations(res) == 2);
    const float* it1 = waft_result_iteration_disparity(res, 1);
    REQUIRE(it1 != nullptr);
    CHECK(std::vector<float>(it1, it1 + want.disparity.size()) == want.iterations[1]);
    CHECK(waft_result_iteration_disparity(res, 2) == nullptr);
    CHECK(waft_result_uncertainty(res) != nullptr);
    CHECK(waft_result_stage_count(res) == int(want.stages.size()));
    CHECK(std::string(waft_result_stage_name(res, 0)) == "encoder");
    CHECK(waft_result_stage_name(res, 99) == nullptr);
    waft_result_free(res);
    waft_image_free(li);
    waft_image_free(ri);
    waft_engine_free(e);
    waft_model_free(m);
  }

  SUBCASE("C API options: devices, iterations, tiles; the same bytes as the C++ API") {
    REQUIRE(waft_device_count() >= 1);
    CHECK(std::string(waft_device_name(0)).find(engine.device().name) != std::string::npos);
    CHECK(std::string(waft_device_name(9999)).empty());
    waft_model* m = nullptr;
    REQUIRE(waft_model_load_ex((kRoot + "/model.pth").c_str(), (kRoot + "/config.yaml").c_str(), 1,
                               0, &m) == WAFT_OK);
    CHECK(waft_model_iterations(m) == 1);
    waft_engine_options o = waft_engine_options_default();
    o.tile_height = 50;
    waft_engine* e = nullptr;
    CHECK(waft_engine_create_ex(m, &o, &e) == WAFT_ERROR_INVALID_ARGUMENT);
    CHECK(std::string(waft_last_error()).find("multiples of 16") != std::string::npos);
    o.tile_height = 48;
    o.tile_width = 64;
    REQUIRE(waft_engine_create_ex(m, &o, &e) == WAFT_OK);
    waft_image *li = nullptr, *ri = nullptr;
    REQUIRE(waft_image_load((kRoot + "/in_64x96/left.png").c_str(), &li) == WAFT_OK);
    REQUIRE(waft_image_load((kRoot + "/in_64x96/right.png").c_str(), &ri) == WAFT_OK);
    waft_result* res = nullptr;
    REQUIRE(waft_engine_run(e, li, ri, &res) == WAFT_OK);
    CHECK(waft_result_iterations(res) == 1);
    ModelOptions one = tiny_options();
    one.iterations = 1;
    EngineOptions tiles;
    tiles.tile_height = 48;
    tiles.tile_width = 64;
    Engine tiled(Model::load(kRoot + "/model.pth", one), tiles);
    const Result want = tiled.run(load_image(kRoot + "/in_64x96/left.png"),
                                  load_image(kRoot + "/in_64x96/right.png"));
    const float* d = waft_result_disparity(res);
    CHECK(std::vector<float>(d, d + want.disparity.size()) == want.disparity);
    waft_result_free(res);
    waft_image_free(li);
    waft_image_free(ri);
    waft_engine_free(e);
    waft_model_free(m);
  }

  SUBCASE("warm start and an iteration callback that stops after the first iteration") {
    const Image l = load_image(kRoot + "/in_64x96/left.png");
    const Image r = load_image(kRoot + "/in_64x96/right.png");
    const Result full = engine.run(l, r);
    RunOptions warm;
    warm.disparity_init = &full.disparity;
    const Result w = engine.run(l, r, warm);
    CHECK(w.iterations_run == 2);
    CHECK(w.disparity != full.disparity);  // started from another estimate
    std::vector<int> seen;
    RunOptions stop;
    stop.on_iteration = [&](int i, const std::vector<float>& d) {
      seen.push_back(i);
      CHECK(d == full.iterations[size_t(i)]);
      return false;
    };
    const Result one = engine.run(l, r, stop);
    CHECK(seen == std::vector<int>{0});
    CHECK(one.iterations_run == 1);
    CHECK(one.disparity == full.iterations[0]);
  }
}

TEST_CASE("api: failures are waft::Error in C++ and statuses with messages in C") {
  CHECK_THROWS_WITH_AS(Model::load("/no/such/model.pth"), doctest::Contains("/no/such/model.pth"),
                       waft::Error);
  ModelOptions bad;
  bad.iterations = -1;
  CHECK_THROWS_WITH_AS(Model::load(kRoot + "/model.pth", bad), doctest::Contains("iterations"),
                       waft::Error);
  const Model model = Model::load(kRoot + "/model.pth", tiny_options());
  EngineOptions unknown;
  unknown.device = "no-such-device-name";
  CHECK_THROWS_WITH_AS(Engine(model, unknown), doctest::Contains("no-such-device-name"),
                       waft::Error);
  EngineOptions odd;
  odd.tile_height = 40;
  odd.tile_width = 64;
  CHECK_THROWS_WITH_AS(Engine(model, odd), doctest::Contains("multiples of 16"), waft::Error);
  EngineOptions down;
  down.scales = {1, 0.5};
  CHECK_THROWS_WITH_AS(Engine(model, down), doctest::Contains("increase"), waft::Error);
  Engine engine(model);
  Image a, b;
  a.height = b.height = 32;
  a.width = 32;
  b.width = 48;
  a.rgb.assign(32 * 32 * 3, 0.f);
  b.rgb.assign(32 * 48 * 3, 0.f);
  CHECK_THROWS_WITH_AS(engine.run(a, b), doctest::Contains("differ in size"), waft::Error);

  waft_model* m = nullptr;
  CHECK(waft_model_load("/no/such/model.pth", nullptr, &m) == WAFT_ERROR_IO);
  CHECK(m == nullptr);
  CHECK(std::string(waft_last_error()).find("/no/such/model.pth") != std::string::npos);
  const fs::path junk = fs::temp_directory_path() / "waft-api-junk.pth";
  std::ofstream(junk) << "not a zip";
  CHECK(waft_model_load(junk.string().c_str(), nullptr, &m) == WAFT_ERROR_FORMAT);
  CHECK(std::string(waft_last_error()).find(junk.string()) != std::string::npos);
  fs::remove(junk);
  CHECK(waft_model_load(nullptr, nullptr, &m) == WAFT_ERROR_INVALID_ARGUMENT);
  REQUIRE(waft_model_load((kRoot + "/model.pth").c_str(), (kRoot + "/config.yaml").c_str(), &m) ==
          WAFT_OK);
  CHECK(std::string(waft_last_error()).empty());
  waft_engine* e = nullptr;
  CHECK(waft_engine_create(m, "no-such-device-name", &e) == WAFT_ERROR_DEVICE);
  CHECK(e == nullptr);
  REQUIRE(waft_engine_create(m, "", &e) == WAFT_OK);
  waft_image* img = nullptr;
  CHECK(waft_image_load("/no/such/left.png", &img) == WAFT_ERROR_IO);
  CHECK(waft_image_from_rgb(nullptr, 4, 4, &img) == WAFT_ERROR_INVALID_ARGUMENT);
  CHECK(waft_image_from_rgb(a.rgb.data(), 0, 4, &img) == WAFT_ERROR_INVALID_ARGUMENT);
  waft_result* r = nullptr;
  CHECK(waft_engine_run(e, nullptr, nullptr, &r) == WAFT_ERROR_INVALID_ARGUMENT);
  CHECK(waft_write_disparity("/no/such/dir/x.pfm", 1, 1, a.rgb.data()) != WAFT_OK);
  CHECK(std::string(waft_status_string(WAFT_ERROR_OUT_OF_MEMORY)) == "WAFT_ERROR_OUT_OF_MEMORY");
  waft_engine_free(e);
  waft_model_free(m);
  waft_model_free(nullptr);  // NULL is accepted by every *_free
  waft_result_free(nullptr);
}

TEST_CASE("api: disparity files round trip through .pfm, .npy and 16-bit .png") {
  const int h = 3, w = 5;
  std::vector<float> d(h * w);
  for (int i = 0; i < h * w; ++i) d[size_t(i)] = 0.25f * float(i) + 1.5f;  // exact in 1/256
  const fs::path dir = fs::temp_directory_path() / "waft-api-files";
  fs::create_directories(dir);
  for (const char* ext : {".pfm", ".npy", ".png"}) {
    const std::string p = (dir / (std::string("d") + ext)).string();
    write_disparity(p, h, w, d);
    int rh = 0, rw = 0;
    CHECK_MESSAGE(read_disparity(p, rh, rw) == d, ext);
    CHECK(rh == h);
    CHECK(rw == w);
  }
  CHECK_THROWS_WITH_AS(write_disparity((dir / "x.pfm").string(), 2, 2, d),
                       doctest::Contains("do not make"), waft::Error);
  CHECK(!fs::exists(dir / "x.pfm"));
  int rh, rw;
  CHECK_THROWS_WITH_AS(read_disparity((dir / "none.pfm").string(), rh, rw),
                       doctest::Contains("no such file"), waft::Error);
  fs::remove_all(dir);
}

TEST_CASE(
    "api: half storage through C++ and C: the same bytes, near float32, tiles and warm starts") {
  CHECK(parse_precision("f16") == Precision::F16);
  CHECK(parse_precision("FLOAT32") == Precision::F32);
  CHECK_THROWS_WITH_AS(parse_precision("int8"), doctest::Contains("precision 'int8'"), waft::Error);
  CHECK(std::string(precision_name(Precision::F16)) == "f16");
  std::ifstream lj(kRoot + "/lowp.json");
  const auto lowp = nlohmann::json::parse(lj);
  const Model model = Model::load(kRoot + "/model.pth", tiny_options());
  EngineOptions half;
  half.precision = Precision::F16;
  Engine engine(model, half);
  const std::string input = "in_64x96";
  const Image l = load_image(kRoot + "/" + input + "/left.png");
  const Image r = load_image(kRoot + "/" + input + "/right.png");
  const Result res = engine.run(l, r);
  const waft::NpyArray ref = waft::read_npy(kRoot + "/" + input + "/disp_pred_f64.npy");
  // The official half run's largest distance from float64, times the allowance of
  // tests/harness.hpp.
  const double bar =
      waft::test::kHalfMaxFactor *
      lowp["cases"][input]["f16_half_emulated"]["disp_pred"]["max_abs"].get<double>();
  const double err = max_diff(res.disparity, ref.data);
  MESSAGE("api f16 " << input << ": max error " << err << " px (bar " << bar << ")");
  CHECK(err <= bar);
  CHECK(err > 0);

  // Tiled (float accumulators over half tiles) and warm-started runs: each within the bar of the
  // same run in float storage (both are near float64; the bar covers the half run's distance).
  EngineOptions tiles = half;
  tiles.tile_height = 48;
  tiles.tile_width = 64;
  EngineOptions tiles32 = tiles;
  tiles32.precision = Precision::F32;
  const Result t16 = Engine(model, tiles).run(l, r), t32 = Engine(model, tiles32).run(l, r);
  MESSAGE("api f16 tiled: max |f16 - f32| " << max_diff(t16.disparity, t32.disparity));
  CHECK(max_diff(t16.disparity, t32.disparity) <= bar);
  Engine engine32(model);
  const Result full32 = engine32.run(l, r);
  RunOptions warm;
  warm.disparity_init = &full32.disparity;
  const Result w16 = engine.run(l, r, warm), w32 = engine32.run(l, r, warm);
  MESSAGE("api f16 warm start: max |f16 - f32| " << max_diff(w16.disparity, w32.disparity));
  CHECK(max_diff(w16.disparity, w32.disparity) <= bar);

  // The C API's precision field gives the C++ API's bytes; bad values are refused.
  waft_model* m = nullptr;
  REQUIRE(waft_model_load((kRoot + "/model.pth").c_str(), (kRoot + "/config.yaml").c_str(), &m) ==
          WAFT_OK);
  waft_engine_options o = waft_engine_options_default();
  CHECK(o.precision == WAFT_PRECISION_F32);
  o.precision = 7;
  waft_engine* e = nullptr;
  CHECK(waft_engine_create_ex(m, &o, &e) == WAFT_ERROR_INVALID_ARGUMENT);
  CHECK(std::string(waft_last_error()).find("precision") != std::string::npos);
  CHECK(e == nullptr);
  o.precision = WAFT_PRECISION_F16;
  REQUIRE(waft_engine_create_ex(m, &o, &e) == WAFT_OK);
  waft_image *li = nullptr, *ri = nullptr;
  REQUIRE(waft_image_from_rgb(l.rgb.data(), l.height, l.width, &li) == WAFT_OK);
  REQUIRE(waft_image_from_rgb(r.rgb.data(), r.height, r.width, &ri) == WAFT_OK);
  waft_result* cres = nullptr;
  REQUIRE(waft_engine_run(e, li, ri, &cres) == WAFT_OK);
  const float* d = waft_result_disparity(cres);
  CHECK(std::vector<float>(d, d + res.disparity.size()) == res.disparity);
  waft_result_free(cres);
  waft_image_free(li);
  waft_image_free(ri);
  waft_engine_free(e);
  waft_model_free(m);
}
