#include "host/half.hpp"

#include <algorithm>
#include <opencv2/core.hpp>

namespace waft {

// OpenCV's converter (vectorised with F16C where the CPU has it) rather than bit twiddling here.
namespace {
constexpr size_t kChunk = size_t(1) << 28;  // cv::Mat sizes are ints
}

void float_to_half(const float* src, size_t n, uint16_t* dst) {
  for (size_t i = 0; i < n; i += kChunk) {
    const int m = static_cast<int>(std::min(kChunk, n - i));
    const cv::Mat in(1, m, CV_32F, const_cast<float*>(src + i));
    cv::Mat out(1, m, CV_16F, dst + i);  // preallocated: convertTo writes into dst
    in.convertTo(out, CV_16F);
  }
}

std::vector<uint16_t> float_to_half(const std::vector<float>& src) {
  std::vector<uint16_t> out(src.size());
  float_to_half(src.data(), src.size(), out.data());
  return out;
}

void half_to_float(const uint16_t* src, size_t n, float* dst) {
  for (size_t i = 0; i < n; i += kChunk) {
    const int m = static_cast<int>(std::min(kChunk, n - i));
    const cv::Mat in(1, m, CV_16F, const_cast<uint16_t*>(src + i));
    cv::Mat out(1, m, CV_32F, dst + i);
    in.convertTo(out, CV_32F);
  }
}

}  // namespace waft
