// waft-bench's JSON on a tiny size: the stable keys and their types (not the timings).
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "tests/harness.hpp"

namespace fs = std::filesystem;

TEST_CASE("bench: waft-bench writes the documented JSON keys") {
  const std::string T = std::string(WAFT_TEST_DATA) + "/official-tiny-s";
  const fs::path json =
      fs::temp_directory_path() / ("waft-bench-" + std::to_string(::getpid()) + ".json");
  const fs::path png =
      fs::temp_directory_path() / ("waft-bench-" + std::to_string(::getpid()) + ".png");
  const std::string cmd = std::string(WAFT_BENCH) + " --weights " + T + "/model.pth --config " + T +
                          "/config.yaml --size 40x56 --warmup 0 --repeat 2 --json " +
                          json.string() + " --plot " + png.string() +
                          " --iters-sweep 1,3 --top 5 > /dev/null 2>&1";
  REQUIRE(std::system(cmd.c_str()) == 0);
  std::ifstream in(json);
  const auto j = nlohmann::json::parse(in);
  fs::remove(json);
  // The plot: a PNG that OpenCV reads back, wide enough for its labels.
  const cv::Mat plot = cv::imread(png.string());
  fs::remove(png);
  CHECK(plot.cols == 1000);
  CHECK(plot.rows > 500);
  CHECK(j["device"].is_string());
  CHECK(j["size"] == nlohmann::json::array({40, 56}));
  CHECK(j["iters"] == 2);
  for (const char* k : {"median", "min", "max"}) CHECK(j["total_ms"][k].is_number());
  CHECK(j["total_ms"]["min"].get<double>() <= j["total_ms"]["max"].get<double>());
  REQUIRE(j["stages"].is_array());
  std::vector<std::string> stages;
  for (const auto& s : j["stages"]) {
    CHECK(s["ms"].is_number());
    stages.push_back(s["name"]);
  }
  CHECK(stages == std::vector<std::string>{"encoder", "classification", "iteration 1",
                                           "iteration 2", "output"});
  REQUIRE(j["iterations"].size() == 2);
  CHECK(j["iterations"][0]["index"] == 1);
  CHECK(j["iterations"][1]["ms"].is_number());
  REQUIRE(j["kernels"].is_array());
  // The device's ceilings, and each family's share of the one that bounds it.
  const double peak_gflops = j["peak_gflops"].get<double>();
  const double peak_gbps = j["peak_gbps"].get<double>();
  CHECK(peak_gflops > 0);
  CHECK(peak_gbps > 0);
  bool has_gemm = false, has_memory = false;
  double flops = 0, ms = 0;
  for (const auto& k : j["kernels"]) {
    CHECK(k["family"].is_string());
    CHECK(k["ms"].is_number());
    CHECK(k["gflops"].is_number());
    REQUIRE(k["pct_peak"].is_number());
    REQUIRE(k["gbps"].is_number());
    CHECK(k["bytes"].get<double>() > 0);
    const std::string bound = k["bound"];
    CHECK((bound == "compute" || bound == "memory"));
    // pct_peak is the family's speed over the ceiling of its kind (recomputed from the other keys).
    const double want = bound == "memory" ? 100 * k["gbps"].get<double>() / peak_gbps
                                          : 100 * k["gflops"].get<double>() / peak_gflops;
    CHECK(k["pct_peak"].get<double>() == doctest::Approx(want).epsilon(1e-9));
    has_gemm = has_gemm || k["family"] == "gemm";
    if (k["family"] == "gemm") CHECK(bound == "compute");
    if (k["family"] == "instancenorm") CHECK(bound == "memory");
    has_memory = has_memory || bound == "memory";
    flops += k["gflops"].get<double>() * k["ms"].get<double>() * 1e6;
    ms += k["ms"].get<double>();
  }
  CHECK(has_gemm);
  CHECK(has_memory);
  // peak_suspect: some compute-bound family other than Winograd (whose FLOPs are the direct
  // convolution's) above 1.05x the FMA peak.
  bool above_peak = false;
  for (const auto& k : j["kernels"])
    if (k["bound"] == "compute" && k["family"] != "winograd")
      above_peak = above_peak || k["gflops"].get<double>() > 1.05 * peak_gflops;
  CHECK(j["peak_suspect"].get<bool>() == above_peak);
  // --top 5: the costliest kernel variants, slowest first, each a part of its family's time.
  REQUIRE(j["top"].is_array());
  REQUIRE(j["top"].size() == 5);
  double prev = 1e300;
  for (const auto& v : j["top"]) {
    const std::string variant = v["variant"];
    const std::string family = variant.substr(0, variant.find('/'));
    double family_ms = -1;
    for (const auto& k : j["kernels"])
      if (k["family"] == family) family_ms = k["ms"].get<double>();
    CHECK(family_ms >= 0);
    CHECK(v["ms"].get<double>() <= family_ms * (1 + 1e-9));
    CHECK(v["ms"].get<double>() <= prev);
    prev = v["ms"].get<double>();
    CHECK(v["launches"].get<int>() >= 1);
    CHECK(v["example"].is_string());
  }
  CHECK(j["device_ms"].get<double>() == doctest::Approx(ms));
  CHECK(j["flops"].get<double>() == doctest::Approx(flops).epsilon(1e-6));
  CHECK(j["pct_peak"].get<double>() ==
        doctest::Approx(100 * j["gflops"].get<double>() / peak_gflops).epsilon(1e-9));
  CHECK(j["tuning"].is_string());
  // --iters-sweep 1,3: one entry per count, in order.
  REQUIRE(j["iters_sweep"].size() == 2);
  CHECK(j["iters_sweep"][0]["iters"] == 1);
  CHECK(j["iters_sweep"][1]["iters"] == 3);
  for (const auto& p : j["iters_sweep"]) {
    CHECK(p["median_ms"].get<double>() > 0);
    CHECK(p["min_ms"].get<double>() <= p["max_ms"].get<double>());
  }
  CHECK(j["peak_device_bytes"].get<double>() > 0);
  CHECK(j["peak_device_bytes"].get<double>() <= j["sum_tensor_bytes"].get<double>());
  CHECK(j["launches"].get<int>() > 100);
}
