// The official WAFT-Stereo architectures as data: the tensor names and shapes of a merged
// checkpoint, generated from a few widths and depths, with seeded random values. Used by the
// benchmark (--arch: latency does not depend on the weight values) and by tests that need a
// real-sized network without downloading one.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "host/weights.hpp"

namespace waft {

struct ArchSpec {
  std::string name;  // "DAv2S-4"
  int enc_dim = 384, enc_depth = 12;
  int iter_dim = 384, iter_depth = 12;
  int iter_patch = 8, res_layers = 4, bins = 41, iters = 3;
  double max_disp = 800;
  int patch = 14, pos_grid = 37;
};

// "dav2s-4", "dav2b-4", "dav2l-5" (case-insensitive). Throws listing the known names.
ArchSpec official_arch(const std::string& name);
std::vector<std::string> official_arch_names();

// Every tensor of the merged checkpoint (names as merge_lora leaves them), values drawn from a
// seeded generator at PyTorch-default-like scales (uniform +-1/sqrt(fan_in); norms 1 and 0).
// With values = false only names and shapes are filled (dtype F32, no data).
TensorMap random_weights(const ArchSpec& a, uint32_t seed = 1, bool values = true);

// The same network as the authors publish it: peft names for the encoder
// (encoder.encoder.base_model.model.*), LoRA factors (rank `rank`) on patch_embed.proj and every
// attn.qkv / attn.proj of the encoder (base weights under .base_layer). `order` receives the
// names in a fixed order (for save_pth).
TensorMap official_checkpoint(const ArchSpec& a, uint32_t seed, int rank,
                              std::vector<std::string>* order, bool values = true);

// The YAML-equivalent metadata (max_disp, iters, bins) of an ArchSpec.
std::map<std::string, std::string> arch_metadata(const ArchSpec& a);

}  // namespace waft
