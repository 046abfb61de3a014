// Host-side weights: reading PyTorch .pth checkpoints (ZIP + restricted unpickler) and
// .safetensors files into float32 host tensors, writing .safetensors, and merging peft LoRA.
// Everything here runs once at load time; nothing here executes code from the file.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace waft {

struct HostTensor {
  std::vector<int64_t> shape;
  std::string dtype;        // as stored: "F32", "F16", "BF16", "F64", "I64", ...
  std::vector<float> data;  // float32 values, row-major; empty for non-float dtypes
  size_t numel() const;
  std::string shape_str() const;  // "(64, 3, 14, 14)"
};

using TensorMap = std::map<std::string, HostTensor>;

struct LoadedWeights {
  TensorMap tensors;
  std::vector<std::string> order;               // tensor names in the file's order
  std::map<std::string, std::string> metadata;  // safetensors __metadata__ (empty for .pth)
  std::string format;                           // "pth" or "safetensors"
  int skipped_non_float = 0;                    // integer/bool tensors ignored
};

// A PyTorch zip checkpoint: a bare state dict, or one under "model" (or "state_dict"); other
// top-level entries (optimizer state, epoch counters) are ignored. Throws waft::Error naming the
// file and the cause (refused global, truncated archive, tensor past its storage, ...).
LoadedWeights load_pth(const std::string& path);
LoadedWeights load_safetensors(const std::string& path);
// Chooses by content (ZIP magic or safetensors header), not by extension.
LoadedWeights load_weights(const std::string& path);

// Writes float32 (or float16 with half=true) tensors and string metadata. Writes to a temporary
// file and renames it, so a failure leaves no partial output.
void save_safetensors(const std::string& path, const TensorMap& tensors,
                      const std::map<std::string, std::string>& metadata, bool half = false);

// Writes a PyTorch zip checkpoint as torch.save({'model': OrderedDict(...)}) does (protocol 2
// pickle, one float32 storage per tensor, in `order`), readable by torch.load and load_pth.
// For test checkpoints in the official on-disk format.
void save_pth(const std::string& path, const TensorMap& tensors,
              const std::vector<std::string>& order);

struct LoraMergeReport {
  int merged = 0;  // modules whose lora_A/lora_B were folded into the base weight
  int rank = 0;    // r of the first merged module (all must agree)
};

// For every peft-wrapped module P (P.base_layer.weight, P.lora_A.default.weight,
// P.lora_B.default.weight): P.weight = base + (alpha / r) * B @ A (convolutions: B [out, r, 1, 1]
// times A [r, in, kh, kw] flattened), P.bias = P.base_layer.bias; the LoRA keys are removed and
// the peft prefix ".base_model.model" is dropped from every name, as merge_and_unload() does.
LoraMergeReport merge_lora(TensorMap& tensors, double alpha);

float half_to_float(uint16_t h);
uint16_t float_to_half(float f);
float bfloat16_to_float(uint16_t b);

}  // namespace waft
