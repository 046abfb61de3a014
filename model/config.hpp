// The resolved configuration of a WAFT-Stereo model: what the official YAML says (MAX_DISP,
// LOSS, TASK, LoRA, PATCH_SIZE), what the tensor shapes say (widths, depths, heads, bins, patch
// sizes: these win), and command-line overrides. Unknown or disagreeing ARCH names give a
// warning, never a wrong network.
#pragma once

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "host/weights.hpp"

namespace waft {

// What the official YAML (configs/SynLarge/*.yaml) sets. Every field is optional.
struct YamlConfig {
  std::optional<double> max_disp;
  std::optional<int> bins;       // from LOSS: mixlap_<n> -> n + 1
  std::optional<int> iters;      // len(ITERATIVE_MODULE.TASK)
  std::optional<int> lora_rank;  // FEATURE_ENCODER.LORA_RANK
  std::optional<double> lora_alpha;
  std::optional<int> iter_patch_size;  // DELTA_ITER / PROP_ITER PATCH_SIZE
  std::string encoder_arch, delta_arch, prop_arch;
};

// Parses the official YAML format. Throws waft::Error naming the file and the key whose value
// has the wrong type.
YamlConfig read_yaml_config(const std::string& path);

struct Overrides {
  std::optional<int> iters;
  std::optional<double> max_disp;
  std::optional<double> lora_alpha;
};

struct VitShape {
  int dim = 0, depth = 0, heads = 0, mlp_hidden = 0;
  std::vector<int> taps;  // blocks whose outputs feed the DPT branches
};

struct ModelConfig {
  VitShape encoder;
  bool layer_scale = true;
  int patch = 14;          // DINOv2 patchify kernel
  int pos_grid = 37;       // stored positional-embedding grid (37 x 37)
  std::vector<int> out_c;  // ProjFeats widths (D/8, D/4, D/2, D)
  int hidden = 0;          // F = out_c[0]: fmap, net and iterative-module width
  VitShape prop, delta;
  std::vector<int> prop_out_c, delta_out_c;
  int iter_patch = 8;  // 2^(number of stride-2 patchify blocks)
  int res_layers = 4;
  int bins = 41;
  double max_disp = 800;
  int iters = 3;
  double lora_alpha = 16;
  int lora_rank = 0;                  // 0: the checkpoint holds merged weights
  std::string name;                   // "DAv2S-4" when the shapes match an official configuration
  std::vector<std::string> notices;   // defaults used
  std::vector<std::string> warnings;  // config/shape disagreements
  size_t parameters = 0;

  std::string describe() const;  // multi-line summary for `waft-stereo info`
  // Key=value pairs stored in converted .safetensors metadata, and read back from it.
  std::map<std::string, std::string> to_metadata() const;
};

// LoRA alpha to merge with: override, YAML, safetensors metadata, else the official 16.
double resolve_lora_alpha(const YamlConfig* yaml, const Overrides& o,
                          const std::map<std::string, std::string>& metadata);

// Derives the architecture from merged tensor names/shapes and applies YAML, metadata and
// overrides. Throws waft::Error naming the missing or inconsistent tensor.
ModelConfig resolve_config(const TensorMap& merged, const YamlConfig* yaml, const Overrides& o,
                           const std::map<std::string, std::string>& metadata,
                           int lora_rank_merged);

}  // namespace waft
