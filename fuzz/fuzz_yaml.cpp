// libFuzzer target: the official-YAML reader on arbitrary text.
#include "fuzz/fuzz_file.hpp"
#include "host/error.hpp"
#include "model/config.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = fuzz_write_file(data, size, ".yaml");
  try {
    waft::read_yaml_config(path);
  } catch (const waft::Error&) {
  }
  return 0;
}
