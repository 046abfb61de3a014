// Configuration: the official YAML, shapes of the real checkpoints (from their key lists), the
// tiny-s fixture, defaults with notices, overrides, and wrong types.
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "host/error.hpp"
#include "host/weights.hpp"
#include "model/config.hpp"
#include "tests/harness.hpp"

using namespace waft;
namespace fs = std::filesystem;

namespace {

const std::string kData = WAFT_TEST_DATA;

// A TensorMap with the names and shapes of a key list ("name (d0, d1) float32"), no values:
// enough for shape-driven resolution.
TensorMap shapes_from_keys(const std::string& path) {
  std::ifstream in(path);
  REQUIRE_MESSAGE(in, path);
  TensorMap t;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    const auto sp = line.find_first_of(" \t");
    const std::string name = line.substr(0, sp);
    const auto open = line.find('('), close = line.find(')');
    HostTensor h;
    h.dtype = "F32";
    std::stringstream dims(line.substr(open + 1, close - open - 1));
    std::string d;
    while (std::getline(dims, d, ','))
      if (d.find_first_not_of(' ') != std::string::npos) h.shape.push_back(std::stoll(d));
    // The names merge_lora gives (these lists carry no values to merge).
    std::string n = name;
    if (n.find(".lora_") != std::string::npos) continue;
    if (auto p = n.find(".base_model.model."); p != std::string::npos) n.erase(p, 17);
    if (auto p = n.find(".base_layer."); p != std::string::npos) n.erase(p, 11);
    t[n] = std::move(h);
  }
  return t;
}

}  // namespace

TEST_CASE("config: the tiny-s fixture resolves to the architecture in its arch.json") {
  LoadedWeights w = load_weights(kData + "/official-tiny-s/model.pth");
  const YamlConfig y = read_yaml_config(kData + "/official-tiny-s/config.yaml");
  REQUIRE(y.lora_alpha.has_value());
  CHECK(*y.lora_alpha == 8);
  const auto rep = merge_lora(w.tensors, *y.lora_alpha);
  const ModelConfig c = resolve_config(w.tensors, &y, {}, {}, rep.rank);
  CHECK(c.encoder.dim == 64);
  CHECK(c.encoder.depth == 4);
  CHECK(c.encoder.heads == 1);
  CHECK(c.encoder.mlp_hidden == 256);
  CHECK(c.encoder.taps == std::vector<int>{0, 1, 2, 3});
  CHECK(c.out_c == std::vector<int>{8, 16, 32, 64});
  CHECK(c.hidden == 8);
  CHECK(c.prop.dim == 64);
  CHECK(c.delta.taps == std::vector<int>{0, 1, 2, 3});
  CHECK(c.iter_patch == 8);
  CHECK(c.res_layers == 4);
  CHECK(c.bins == 41);
  CHECK(c.max_disp == 48);
  CHECK(c.iters == 2);
  CHECK(c.lora_rank == 4);
  CHECK(c.pos_grid == 37);
  // arch.json's n_params less the LoRA factors folded away: patch_embed A (4,3,14,14) and
  // B (64,4,1,1), and per block qkv A (4,64), B (192,4) and proj A (4,64), B (64,4).
  CHECK(c.parameters ==
        1075974 - (4 * 3 * 14 * 14 + 64 * 4) - 4 * (4 * 64 + 192 * 4 + 4 * 64 + 64 * 4));
  // ARCH names tiny_d64_l4 are not official: a warning, the shapes win.
  CHECK(!c.warnings.empty());
}

TEST_CASE("config: the real checkpoints' shapes give the official configurations") {
  const std::string keys = std::string(WAFT_SHARED_DIR) + "/fixtures/official-keys";
  if (!fs::exists(keys)) {
    MESSAGE("skipped: " << keys << " is absent");
    return;
  }
  struct Want {
    const char* name;
    int dim, depth, taps3, iters;
  };
  for (const Want& w : {Want{"DAv2S-4", 384, 12, 11, 3}, Want{"DAv2B-4", 768, 12, 11, 3},
                        Want{"DAv2L-5", 1024, 24, 23, 4}}) {
    TensorMap t = shapes_from_keys(keys + "/" + w.name + ".keys.txt");
    const YamlConfig y = read_yaml_config(keys + "/" + w.name + ".yaml");
    const ModelConfig c = resolve_config(t, &y, {}, {}, 8);
    CHECK(c.name == w.name);
    CHECK(c.encoder.dim == w.dim);
    CHECK(c.encoder.depth == w.depth);
    CHECK(c.encoder.heads == w.dim / 64);
    CHECK(c.encoder.taps.back() == w.taps3);
    CHECK(c.hidden == w.dim / 8);
    CHECK(c.prop.dim == 384);
    CHECK(c.delta.taps == std::vector<int>{2, 5, 8, 11});
    CHECK(c.bins == 41);
    CHECK(c.max_disp == 800);
    CHECK(c.iters == w.iters);
    CHECK(c.lora_alpha == 16);
    CHECK(c.warnings.empty());
    CHECK(c.notices.empty());
  }
}

TEST_CASE("config: defaults with notices, overrides, and wrong YAML types") {
  LoadedWeights w = load_weights(kData + "/official-tiny-s/model.pth");
  merge_lora(w.tensors, 8);
  const ModelConfig d = resolve_config(w.tensors, nullptr, {}, {}, 4);
  CHECK(d.max_disp == 800);
  CHECK(d.iters == 3);
  CHECK(d.lora_alpha == 16);
  CHECK(d.notices.size() == 2);
  Overrides o;
  o.iters = 7;
  o.max_disp = 100;
  const ModelConfig ov = resolve_config(w.tensors, nullptr, o, {}, 4);
  CHECK(ov.iters == 7);
  CHECK(ov.max_disp == 100);
  CHECK(ov.notices.empty());
  // Metadata written by `convert` replaces the YAML.
  const ModelConfig m = resolve_config(w.tensors, nullptr, {}, d.to_metadata(), 0);
  CHECK(m.notices.empty());

  const fs::path bad =
      fs::temp_directory_path() / ("waft-bad-" + std::to_string(::getpid()) + ".yaml");
  std::ofstream(bad) << "WAFT:\n  MAX_DISP: lots\n";
  std::string e;
  try {
    read_yaml_config(bad);
  } catch (const Error& x) {
    e = x.what();
  }
  CHECK(e.find("WAFT.MAX_DISP has the wrong type") != std::string::npos);
  std::ofstream(bad, std::ios::trunc) << "WAFT:\n  ITERATIVE_MODULE:\n    TASK: 3\n";
  CHECK_THROWS_AS(read_yaml_config(bad), Error);
  fs::remove(bad);
  // A missing tensor is named.
  w.tensors.erase("prop_bins_head.fc2.weight");
  try {
    resolve_config(w.tensors, nullptr, {}, {}, 4);
  } catch (const Error& x) {
    e = x.what();
  }
  CHECK(e.find("prop_bins_head.fc2.weight") != std::string::npos);
}
