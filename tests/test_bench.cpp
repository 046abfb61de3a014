// waft-bench's JSON on a tiny size: the stable keys and their types (not the timings).
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "tests/harness.hpp"

namespace fs = std::filesystem;

TEST_CASE("bench: waft-bench writes the documented JSON keys") {
  const std::string T = std::string(WAFT_TEST_DATA) + "/official-tiny-s";
  const fs::path json =
      fs::temp_directory_path() / ("waft-bench-" + std::to_string(::getpid()) + ".json");
  const std::string cmd = std::string(WAFT_BENCH) + " --weights " + T + "/model.pth --config " + T +
                          "/config.yaml --size 40x56 --warmup 0 --repeat 2 --json " +
                          json.string() + " > /dev/null 2>&1";
  REQUIRE(std::system(cmd.c_str()) == 0);
  std::ifstream in(json);
  const auto j = nlohmann::json::parse(in);
  fs::remove(json);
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
  bool has_gemm = false;
  for (const auto& k : j["kernels"]) {
    CHECK(k["family"].is_string());
    CHECK(k["ms"].is_number());
    CHECK(k["gflops"].is_number());
    has_gemm = has_gemm || k["family"] == "gemm";
  }
  CHECK(has_gemm);
  CHECK(j["peak_device_bytes"].get<double>() > 0);
  CHECK(j["peak_device_bytes"].get<double>() <= j["sum_tensor_bytes"].get<double>());
  CHECK(j["launches"].get<int>() > 100);
}
