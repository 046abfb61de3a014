// libFuzzer target: the restricted unpickler on arbitrary bytes. It must either return a value
// or throw waft::Error; never crash, hang, or allocate without bound.
#include <cstddef>
#include <cstdint>

#include "host/error.hpp"
#include "host/pickle.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    waft::unpickle(data, size);
  } catch (const waft::Error&) {
  }
  return 0;
}
