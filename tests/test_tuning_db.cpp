// The tuning database (host/tuning_db.cpp): which stored tables count for a device, and that a
// cache written on one machine is not read as another's when the two carry the same device
// name (PoCL names a Zen 1 and a Zen 3 virtual machine alike).
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "host/device.hpp"
#include "host/tuning.hpp"
#include "host/tuning_db.hpp"
#include "tests/harness.hpp"

using namespace waft;
namespace fs = std::filesystem;

namespace {

DeviceInfo fake_device(uint64_t cache_bytes) {
  DeviceInfo d;
  d.name = "pthread-haswell-AMD EPYC";
  d.platform_name = "Portable Computing Language";
  d.driver_version = "3.1+debian";
  d.compute_units = 2;
  d.global_mem_cache_bytes = cache_bytes;
  return d;
}

}  // namespace

TEST_CASE("tuning db: a table counts for the device it names, with its hardware where recorded") {
  const DeviceInfo zen3 = fake_device(32u << 20);
  const std::string key = "pthread-haswell-AMD EPYC | Portable Computing Language | 3.1+debian";
  const std::string hw = device_hardware(zen3);
  CHECK(hw == "2 compute units, 32768 KiB cache");
  CHECK(tuning_table_matches({{"device", key}, {"hardware", hw}}, key, hw));
  // Written before the hardware was recorded: the device key alone decides.
  CHECK(tuning_table_matches({{"device", key}}, key, hw));
  CHECK_FALSE(tuning_table_matches(
      {{"device", key}, {"hardware", device_hardware(fake_device(8u << 20))}}, key, hw));
  CHECK_FALSE(tuning_table_matches({{"device", key + "x"}, {"hardware", hw}}, key, hw));
  CHECK_FALSE(tuning_table_matches(nlohmann::json::array(), key, hw));
}

TEST_CASE("tuning db: choices stored on one machine are not found on another of the same name") {
  const fs::path dir = fs::temp_directory_path() / ("waft-tuning-db-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const nlohmann::json value = {{"rows", 6}, {"col_vectors", 1}};
  {
    TuningDb zen3(fake_device(32u << 20), dir.string());
    zen3.store("gemm", "n=1152 k=384", value);
    REQUIRE(fs::exists(zen3.path()));
    std::ifstream f(zen3.path());
    const nlohmann::json doc = nlohmann::json::parse(f);
    CHECK(doc.at("hardware") == zen3.hardware());
    CHECK(doc.at("device") == zen3.device_key());
  }
  TuningDb again(fake_device(32u << 20), dir.string());
  const auto found = again.find("gemm", "n=1152 k=384");
  if (tune_mode() == TuneMode::Force) {
    CHECK_FALSE(found.has_value());  // WAFT_TUNE=force: only what this object measured counts
  } else {
    REQUIRE(found.has_value());
    CHECK(*found == value);
  }
  TuningDb zen1(fake_device(8u << 20), dir.string());
  CHECK(zen1.path() != again.path());
  CHECK_FALSE(zen1.find("gemm", "n=1152 k=384").has_value());
  fs::remove_all(dir);
}

TEST_CASE("tuning db: a choice's description lists every candidate's time the tuner kept") {
  // The Winograd tuner's entry (host/ops/conv2d.cpp tune_winograd): choice, its time, the
  // heuristic's, and every candidate's under candidates_ms.
  const nlohmann::json w = {
      {"m", 6},
      {"choice", "F(6x6,3x3)"},
      {"ms", 2.5},
      {"heuristic", "direct"},
      {"heuristic_ms", 7.25},
      {"candidates_ms", {{"direct", 7.25}, {"F(6x6,3x3)", 2.5}, {"F(4x4,3x3)", 2.75}}}};
  CHECK(describe_choice(w) ==
        "F(6x6,3x3) (2.5 ms; heuristic direct 7.25 ms) [measured: F(4x4,3x3) 2.75 ms, "
        "F(6x6,3x3) 2.5 ms, direct 7.25 ms]");
  // Entries without it (the GEMM's, and Winograd entries stored before) as before.
  const nlohmann::json gm = {
      {"rows", 6}, {"col_vectors", 1}, {"ms", 9.5}, {"heuristic", "6x16"}, {"heuristic_ms", 9.5}};
  CHECK(describe_choice(gm) == "6x16 (9.5 ms; heuristic 6x16 9.5 ms)");
  nlohmann::json old = w;
  old.erase("candidates_ms");
  CHECK(describe_choice(old) == "F(6x6,3x3) (2.5 ms; heuristic direct 7.25 ms)");
}

TEST_CASE("tuning: WAFT_WINOGRAD takes 0 or a transform size and names the sizes when it refuses") {
  CHECK(winograd_sizes_text() == "2, 4 or 6");
  DeviceInfo cpu = fake_device(0);
  cpu.device_class = DeviceClass::CPU;
  const char* old = std::getenv("WAFT_WINOGRAD");
  const std::string keep = old ? old : "";
  ::setenv("WAFT_WINOGRAD", "4", 1);
  CHECK(Tuning::for_device(cpu).conv_winograd == 4);
  ::setenv("WAFT_WINOGRAD", "0", 1);
  CHECK(Tuning::for_device(cpu).conv_winograd == 0);
  for (const char* bad : {"3", "8", "44", "x"}) {
    ::setenv("WAFT_WINOGRAD", bad, 1);
    const std::string want =
        std::string("WAFT_WINOGRAD='") + bad + "': expected 0 (direct), 2, 4 or 6";
    CHECK_THROWS_WITH_AS(Tuning::for_device(cpu), doctest::Contains(want.c_str()), Error);
  }
  if (old)
    ::setenv("WAFT_WINOGRAD", keep.c_str(), 1);
  else
    ::unsetenv("WAFT_WINOGRAD");
}
