// The generated official architectures: names and shapes equal the real checkpoints' key lists
// (after the LoRA merge renames them), and a DAv2S-4-sized network runs on a small input.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "model/arch.hpp"
#include "model/config.hpp"
#include "model/waft.hpp"
#include "tests/harness.hpp"

using namespace waft;
namespace fs = std::filesystem;

TEST_CASE("arch: generated names and shapes equal the official checkpoints' (merged)") {
  const std::string keys = std::string(WAFT_SHARED_DIR) + "/fixtures/official-keys";
  if (!fs::exists(keys)) {
    MESSAGE("skipped: " << keys << " is absent");
    return;
  }
  for (const std::string n : {"DAv2S-4", "DAv2B-4", "DAv2L-5"}) {
    const TensorMap gen = random_weights(official_arch(n), 1, false);
    std::ifstream in(keys + "/" + n + ".keys.txt");
    std::string line;
    size_t count = 0;
    while (std::getline(in, line)) {
      if (line.empty() || line[0] == '#') continue;
      std::string name = line.substr(0, line.find_first_of(" \t"));
      if (name.find(".lora_") != std::string::npos) continue;
      if (auto p = name.find(".base_model.model."); p != std::string::npos) name.erase(p, 17);
      if (auto p = name.find(".base_layer."); p != std::string::npos) name.erase(p, 11);
      const std::string shape = line.substr(line.find('('), line.find(')') - line.find('(') + 1);
      auto it = gen.find(name);
      REQUIRE_MESSAGE(it != gen.end(), n << ": generated weights lack " << name);
      CHECK_MESSAGE(it->second.shape_str() == shape, n << " " << name);
      ++count;
    }
    CHECK_MESSAGE(count == gen.size(),
                  n << ": " << gen.size() << " generated, " << count << " official");
  }
}

TEST_CASE("arch: a DAv2S-4-sized network with random weights runs and gives finite output") {
  const ArchSpec a = official_arch("dav2s-4");
  TensorMap w = random_weights(a, 7);
  const ModelConfig c = resolve_config(w, nullptr, {}, arch_metadata(a), 0);
  CHECK(c.name == "DAv2S-4");
  WaftModel model(test::device(), std::move(w), c);
  WaftGraph graph(model, 32, 48);
  const auto left = test::random_vector(32 * 48 * 3, 1, 0.f, 255.f);
  const auto right = test::random_vector(32 * 48 * 3, 2, 0.f, 255.f);
  const WaftOutputs out = graph.run(left, right);
  REQUIRE(out.disparity.size() == size_t(32 * 48));
  CHECK(out.iter_disparity.size() == 3);
  for (float v : out.disparity) REQUIRE(std::isfinite(v));
  // The planner on the whole network: no two arena tensors whose lifetimes meet share bytes
  // (the planner tries several placement orders and keeps the smallest arena).
  const Graph& g = graph.graph();
  std::vector<TensorId> arena;
  for (TensorId t = 0; t < g.tensor_count(); ++t)
    if (!g.desc(t).is_external && g.desc(t).view_of == kNoTensor) arena.push_back(t);
  int overlaps = 0, shared = 0;
  for (size_t i = 0; i < arena.size(); ++i)
    for (size_t j = i + 1; j < arena.size(); ++j) {
      if (!g.share_memory(arena[i], arena[j])) continue;
      ++shared;
      const TensorDesc &a = g.desc(arena[i]), &b = g.desc(arena[j]);
      if (!(a.last_use < b.first_use || b.last_use < a.first_use)) {
        ++overlaps;
        if (overlaps <= 5)
          FAIL_CHECK(a.name << " [" << a.first_use << "," << a.last_use << "] shares bytes with "
                            << b.name << " [" << b.first_use << "," << b.last_use << "]");
      }
    }
  CHECK(overlaps == 0);
  CHECK(shared > 0);
  MESSAGE("DAv2S-4 at 32x48: " << graph.graph().nodes().size() << " kernels, peak "
                               << graph.graph().memory_plan().peak_bytes << " B of "
                               << graph.graph().memory_plan().sum_bytes << " B");
}

TEST_CASE("arch: the generated official-format checkpoints have exactly the official keys") {
  const std::string keys = std::string(WAFT_SHARED_DIR) + "/fixtures/official-keys";
  if (!fs::exists(keys)) {
    MESSAGE("skipped: " << keys << " is absent");
    return;
  }
  for (const std::string n : {"DAv2S-4", "DAv2B-4", "DAv2L-5"}) {
    std::vector<std::string> order;
    const TensorMap gen = official_checkpoint(official_arch(n), 1, 8, &order, false);
    CHECK(order.size() == gen.size());
    std::ifstream in(keys + "/" + n + ".keys.txt");
    std::string line;
    size_t count = 0;
    while (std::getline(in, line)) {
      if (line.empty() || line[0] == '#') continue;
      const std::string name = line.substr(0, line.find_first_of(" \t"));
      const std::string shape = line.substr(line.find('('), line.find(')') - line.find('(') + 1);
      auto it = gen.find(name);
      REQUIRE_MESSAGE(it != gen.end(), n << ": generated checkpoint lacks " << name);
      CHECK_MESSAGE(it->second.shape_str() == shape, n << " " << name);
      ++count;
    }
    CHECK(count == gen.size());
  }
}

TEST_CASE("arch: a small official-format checkpoint round-trips through save_pth and load_pth") {
  // DAv2S-4 with rank-2 LoRA: written as torch.save would, read back, merged, resolved.
  const fs::path f = fs::temp_directory_path() / "waft-arch-roundtrip.pth";
  std::vector<std::string> order;
  const TensorMap t = official_checkpoint(official_arch("dav2s-4"), 3, 2, &order);
  save_pth(f.string(), t, order);
  LoadedWeights w = load_weights(f.string());
  fs::remove(f);
  REQUIRE(w.tensors.size() == t.size());
  for (const auto& [k, v] : t) CHECK(w.tensors.at(k).data == v.data);
  const auto rep = merge_lora(w.tensors, 4.0);
  CHECK(rep.merged == 1 + 2 * 12);
  CHECK(rep.rank == 2);
  const ModelConfig c = resolve_config(w.tensors, nullptr, {}, {}, rep.rank);
  CHECK(c.name == "DAv2S-4");
}
