// Conversions between float and IEEE half (binary16) on the host, for tensors stored as half on
// the device (--precision f16): inputs and constants on the way in, outputs on the way out.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace waft {

// Round to nearest even, as the kernels' vstore_half; overflow gives +-inf, NaN stays NaN.
void float_to_half(const float* src, size_t n, uint16_t* dst);
std::vector<uint16_t> float_to_half(const std::vector<float>& src);
void half_to_float(const uint16_t* src, size_t n, float* dst);  // exact

}  // namespace waft
