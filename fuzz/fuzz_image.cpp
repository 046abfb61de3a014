// libFuzzer target: the image input path of the tools on an arbitrary file: load_rgb (OpenCV's
// decoders, then the depth/channel conversions), read_pfm (ground truth) and read_npy. Each must
// return or throw waft::Error; never crash, hang, or allocate without bound.
#include <opencv2/core/utils/logger.hpp>

#include "fuzz/fuzz_file.hpp"
#include "host/error.hpp"
#include "host/image_io.hpp"
#include "host/npy.hpp"

// OpenCV's decoders log every header they reject; the fuzzer's output stays readable without.
extern "C" int LLVMFuzzerInitialize(int*, char***) {
  cv::utils::logging::setLogLevel(cv::utils::logging::LOG_LEVEL_SILENT);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = fuzz_write_file(data, size, ".img");
  try {
    const waft::RgbImage img = waft::load_rgb(path);
    if (img.data.size() != size_t(img.height) * img.width * 3) __builtin_trap();
  } catch (const waft::Error&) {
  }
  try {
    int h = 0, w = 0;
    const std::vector<float> d = waft::read_pfm(path, h, w);
    if (d.size() != size_t(h) * w) __builtin_trap();
  } catch (const waft::Error&) {
  }
  try {
    waft::read_npy(path);
  } catch (const waft::Error&) {
  }
  return 0;
}
