// The tuning database (host/tuning_db.cpp): which stored tables count for a device, and that a
// cache written on one machine is not read as another's when the two carry the same device
// name (PoCL names a Zen 1 and a Zen 3 virtual machine alike).
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "host/device.hpp"
#include "host/ops/attention.hpp"
#include "host/ops/conv2d.hpp"
#include "host/ops/gemm.hpp"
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

TEST_CASE("tuning db: a choice measured against another heuristic is measured again") {
  // The tuners keep their heuristic unless a candidate beats it by a margin, so an entry made
  // against an older heuristic (the AVX2 attention's 4x16 before d4218aa made it 6x16) must not
  // outlive an engine update: find() with today's heuristic does not answer it.
  const fs::path dir =
      fs::temp_directory_path() / ("waft-tuning-heuristic-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  DeviceInfo other = fake_device(4u << 20);  // no embedded table names these figures
  other.name = "a device no committed table names";
  const nlohmann::json old_value = {{"queries", 4}, {"key_vectors", 1}, {"heuristic", "4x16"}};
  {
    TuningDb db(other, dir.string());
    db.store("attention", "cpu d=64", old_value);
  }
  TuningDb db(other, dir.string());
  if (tune_mode() != TuneMode::Force) {
    CHECK(db.find("attention", "cpu d=64", "4x16") == old_value);
    CHECK(db.find("attention", "cpu d=64") == old_value);  // no heuristic given: any entry
  }
  CHECK_FALSE(db.find("attention", "cpu d=64", "6x16").has_value());
  // The listing (`waft-stereo devices`, waft-bench) against an AVX2 Tuning, whose heuristic is
  // 6x16, leaves it out; without a Tuning it lists what is stored.
  DeviceInfo avx2;
  avx2.device_class = DeviceClass::CPU;
  avx2.native_float_width = 8;
  const Tuning tu = Tuning::for_device(avx2);
  CHECK_FALSE(db.entries(&tu).contains("attention cpu d=64"));
  if (tune_mode() != TuneMode::Force) CHECK(db.entries().contains("attention cpu d=64"));
  // An entry without the field (written by hand) counts only where no heuristic is asked for.
  TuningDb fresh(other, "");
  fresh.store("gemm", "n=48 k=96", {{"rows", 4}, {"col_vectors", 1}});
  CHECK(fresh.find("gemm", "n=48 k=96").has_value());
  CHECK_FALSE(fresh.find("gemm", "n=48 k=96", "6x16").has_value());
  // The embedded tables are filtered the same way (the Zen 3 table names this fake device).
  if (tune_mode() != TuneMode::Force) {
    TuningDb zen3(fake_device(32u << 20), "");
    const auto a = zen3.find("attention", "cpu d=64", "6x16");
    REQUIRE(a.has_value());
    CHECK(a->value("heuristic", std::string()) == "6x16");
    CHECK_FALSE(zen3.find("attention", "cpu d=64", "4x16").has_value());
  }
  fs::remove_all(dir);
}

TEST_CASE("tuning: the heuristics are named as the tuners' entries name them") {
  DeviceInfo info;
  info.device_class = DeviceClass::CPU;
  info.native_float_width = 8;  // AVX2: 6 rows or queries x 16, 6 pixels x 16 channels
  const Tuning avx2 = Tuning::for_device(info);
  CHECK(avx2.heuristic_name("gemm", "n=1152 k=384") == "6x16");
  CHECK(avx2.heuristic_name("attention", "cpu d=64") == "6x16");
  CHECK(avx2.heuristic_name("conv2d", "cpu nv=1") == "6 px x 16");
  CHECK(avx2.heuristic_name("winograd", "3x3 s1 c=48") == "direct");
  info.native_float_width = 16;  // AVX-512: 8 x 32, and 8 x 48 for 48 columns (no padding)
  const Tuning avx512 = Tuning::for_device(info);
  CHECK(avx512.heuristic_name("gemm", "n=1152 k=384") == "8x32");
  CHECK(avx512.heuristic_name("gemm", "n=48 k=96") == "8x48");
  CHECK(avx512.heuristic_name("attention", "cpu d=64") == "8x32");
  CHECK(avx512.heuristic_name("softmax", "any") == "");
  CHECK(avx512.heuristic_name("gemm", "n=48") == "");
}

TEST_CASE("tuning db: every committed table was measured against today's heuristics") {
  // Else its entries are ignored (the test above) and a first use on that device measures them
  // again: the table would have stopped being the default it is committed as. A table's vector
  // width comes from its PoCL target; a table for another target needs a line here.
  for (const auto& t : embedded_tuning_tables()) {
    CAPTURE(t.name);
    const nlohmann::json j = nlohmann::json::parse(t.json);
    const std::string device = j.at("device");
    DeviceInfo info;
    info.device_class = DeviceClass::CPU;
    if (device.rfind("pthread-haswell", 0) == 0)
      info.native_float_width = 8;
    else if (device.rfind("pthread-skylake-avx512", 0) == 0)
      info.native_float_width = 16;
    else
      FAIL("no vector width known for the table's device " << device);
    const Tuning tu = Tuning::for_device(info);
    const auto name16 = [](int a, int vectors) {
      return std::to_string(a) + "x" + std::to_string(16 * vectors);
    };
    for (const auto& [k, e] : j.at("entries").items()) {
      CAPTURE(k);
      const nlohmann::json& v = e.at("value");
      const std::string family = k.substr(0, k.find(' ')), key = k.substr(k.find(' ') + 1);
      std::string want;
      if (family == "gemm") {
        int n = 0, kk = 0;
        REQUIRE(std::sscanf(key.c_str(), "n=%d k=%d", &n, &kk) == 2);
        // The key is one that ops::gemm_tuning_key makes (a misspelt activation would never
        // be looked up).
        CHECK((key == ops::gemm_tuning_key(n, kk) ||
               key == ops::gemm_tuning_key(n, kk, ops::Act::Gelu) ||
               key == ops::gemm_tuning_key(n, kk, ops::Act::Silu)));
        const GemmTile h = tu.gemm_cpu_heuristic(n);
        want = name16(h.rows, h.col_vectors);
      } else if (family == "attention") {
        const auto h = tu.attn_cpu_heuristic();
        want = name16(h.first, h.second);
      } else if (family == "conv2d") {
        int vectors = 0;
        REQUIRE(std::sscanf(key.c_str(), "cpu nv=%d", &vectors) == 1);
        want = std::to_string(tu.conv_cpu_pixel_candidates(vectors).at(0)) + " px x " +
               std::to_string(16 * vectors);
      } else if (family == "winograd") {
        int c = 0;
        REQUIRE(std::sscanf(key.c_str(), "3x3 s1 c=%d", &c) == 1);
        // A class key that ops::conv3x3_winograd_choice looks up (a misspelt one never would).
        CHECK(key == ops::conv3x3_winograd_key(c, c));
        want = "direct";
      } else {
        FAIL("no heuristic known for the family " << family);
      }
      CHECK(v.value("heuristic", std::string()) == want);
    }
  }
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
  test::ScopedEnv winograd("WAFT_WINOGRAD", "4");
  CHECK(Tuning::for_device(cpu).conv_winograd == 4);
  winograd.set("0");
  CHECK(Tuning::for_device(cpu).conv_winograd == 0);
  for (const char* bad : {"3", "8", "44", "x"}) {
    winograd.set(bad);
    const std::string want =
        std::string("WAFT_WINOGRAD='") + bad + "': expected 0 (direct), 2, 4 or 6";
    CHECK_THROWS_WITH_AS(Tuning::for_device(cpu), doctest::Contains(want.c_str()), Error);
  }
}

TEST_CASE("tuning db: first-use measuring stops at the budget, estimated per candidate") {
  // WAFT_TUNE_BUDGET is read when the database opens; charge() and budget_allows() are what the
  // tuners call around each measurement (host/ops/gemm.cpp, attention.cpp, conv2d.cpp).
  {
    ScopedEnv budget("WAFT_TUNE_BUDGET", "10");
    TuningDb db(fake_device(32u << 20), "");
    CHECK(db.budget_allows("gemm n=1 k=1", 100));      // nothing measured yet: the first one runs
    db.charge(6, 3);                                   // 2 s a candidate so far
    CHECK(db.budget_allows("gemm n=2 k=2", 2));        // 6 + 2 x 2 = 10: fits
    CHECK_FALSE(db.budget_allows("gemm n=3 k=3", 3));  // 6 + 3 x 2 = 12: does not
    // Refused once, refused from then on, a smaller one too (8 s would fit): one choice per key
    // for the whole process.
    CHECK_FALSE(db.budget_allows("gemm n=4 k=4", 1));
  }
  {
    ScopedEnv budget("WAFT_TUNE_BUDGET", "0");  // stored choices only: not even a first one
    TuningDb db(fake_device(32u << 20), "");
    CHECK_FALSE(db.budget_allows("gemm n=1 k=1", 1));
  }
  {
    ScopedEnv budget("WAFT_TUNE_BUDGET", "none");
    CHECK(tune_budget_seconds() < 0);
    TuningDb db(fake_device(32u << 20), "");
    db.charge(1e6, 1);
    CHECK(db.budget_allows("gemm n=1 k=1", 1000));
  }
  for (const char* unset : {static_cast<const char*>(nullptr), ""}) {
    ScopedEnv budget("WAFT_TUNE_BUDGET", unset);
    CHECK(tune_budget_seconds() == kTuneBudgetSeconds);
  }
  {
    ScopedEnv budget("WAFT_TUNE_BUDGET", "2.5");
    CHECK(tune_budget_seconds() == 2.5);
  }
  for (const char* bad : {"abc", "-1", "10s", "nan", "inf"}) {
    CAPTURE(bad);
    ScopedEnv budget("WAFT_TUNE_BUDGET", bad);
    CHECK_THROWS_WITH_AS(tune_budget_seconds(), doctest::Contains("WAFT_TUNE_BUDGET='"), Error);
  }
}

TEST_CASE("tuning db: every tuner past the budget keeps its heuristic and stores nothing") {
  if (tune_mode() == TuneMode::Off) {
    MESSAGE("WAFT_TUNE=off: nothing is measured");
    return;
  }
  // A budget of 0: nothing is built or timed below. force: the committed table for this device
  // (if there is one) does not answer, and find() answers only what this process stored.
  ScopedEnv budget("WAFT_TUNE_BUDGET", "0"), force("WAFT_TUNE", "force");
  auto dev = test::device_with_memory_tuning();
  if (dev->tuning().gemm != KernelStyle::CPU || dev->tuning().attention != KernelStyle::CPU) {
    MESSAGE("the device runs the tiled kernels: no CPU blocking to measure");
    return;
  }
  Graph g(dev);
  const Tuning& tu = g.tuning();
  TuningDb& db = dev->tuning_db();
  CHECK(ops::gemm_cpu_tile(g, 1152, 384) == tu.gemm_cpu_heuristic(1152));
  CHECK_FALSE(db.find("gemm", ops::gemm_tuning_key(1152, 384)));
  CHECK(ops::gemm_cpu_tile(g, 1536, 384, ops::Act::Gelu) == tu.gemm_cpu_heuristic(1536));
  CHECK_FALSE(db.find("gemm", ops::gemm_tuning_key(1536, 384, ops::Act::Gelu)));
  CHECK(ops::attention_cpu_blocking(g) == tu.attn_cpu_heuristic());
  CHECK_FALSE(db.find("attention", kAttentionTuneKey));
  if (tu.conv == KernelStyle::CPU) {
    for (int vectors : {1, 2, 3}) {
      CAPTURE(vectors);
      CHECK(ops::conv_cpu_pixels_choice(g, vectors) == tu.conv_cpu_pixels[vectors - 1]);
      CHECK_FALSE(db.find("conv2d", "cpu nv=" + std::to_string(vectors)));
    }
    // Direct, the heuristic; its pixel tuner (which it asks first) refused as well.
    for (int c : {48, 384}) {
      CAPTURE(c);
      CHECK(ops::conv3x3_winograd_choice(g, c, c) == 0);
      CHECK_FALSE(db.find("winograd", ops::conv3x3_winograd_key(c, c)));
    }
  }
}
