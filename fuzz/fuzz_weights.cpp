// libFuzzer target: load_weights (.pth through libzip and the unpickler, or .safetensors) on an
// arbitrary file, then the LoRA merge. Errors must be waft::Error.
#include "fuzz/fuzz_file.hpp"
#include "host/error.hpp"
#include "host/weights.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = fuzz_write_file(data, size, ".bin");
  try {
    waft::LoadedWeights w = waft::load_weights(path);
    waft::merge_lora(w.tensors, 16.0);
  } catch (const waft::Error&) {
  }
  return 0;
}
