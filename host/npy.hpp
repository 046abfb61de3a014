// NumPy .npy files (version 1/2, little-endian float32/float64, C order): read for test
// references and tools, written for outputs (disparity, depth) in float32.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace waft {

struct NpyArray {
  std::vector<int64_t> shape;
  std::vector<float> data;  // converted to float32
  std::string dtype;        // "<f4" or "<f8" as stored
};

NpyArray read_npy(const std::string& path);
// Writes float32; to a temporary file renamed into place.
void write_npy(const std::string& path, const std::vector<int64_t>& shape,
               const std::vector<float>& data);

}  // namespace waft
