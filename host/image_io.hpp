// Image input and disparity output for the tools: stereo pairs through OpenCV (8/16-bit, gray,
// RGB, RGBA, converted with a notice), disparities to .npy, .pfm or a colour-mapped .png.
// Every writer goes through a temporary file, so a failed run leaves no partial output.
#pragma once

#include <opencv2/core/mat.hpp>
#include <string>
#include <utility>
#include <vector>

namespace waft {

struct RgbImage {
  int height = 0, width = 0;
  std::vector<float> data;           // [H, W, 3] RGB, values 0..255
  std::vector<std::string> notices;  // conversions applied (gray -> RGB, 16 -> 8 bit, ...)
};

// Throws waft::Error naming the file when it is missing, not an image, or empty.
RgbImage load_rgb(const std::string& path);

// Throws unless `path` is a file in a supported image format (PNG, JPEG, TIFF, BMP, PNM, WebP,
// by its first bytes) whose header claims no more pixels than the reader's limit: checked before
// any decoder sees the file (Debian's OpenCV hands unknown formats to decoders that abort).
void check_image_file(const std::string& path);

// cv::imread(path, flags) after check_image_file, with the decoded size checked too.
cv::Mat read_image_checked(const std::string& path, int flags);

// [H, W] float disparity. The format follows the extension: .npy (float32), .pfm (Middlebury,
// float32, bottom row first), .png (16-bit, disparity x 256 rounded, the KITTI convention;
// negative values become 0).
void write_disparity(const std::string& path, int height, int width,
                     const std::vector<float>& disparity);

// A colourised map (OpenCV's TURBO colour map) of [H, W] values scaled from [lo, hi] to the
// colour range; lo >= hi: the values' own min-max range. Returns the range used.
std::pair<float, float> write_colormap(const std::string& path, int height, int width,
                                       const std::vector<float>& values, float lo = 0,
                                       float hi = 0);

// Middlebury PFM (one channel), for ground truth and outputs.
std::vector<float> read_pfm(const std::string& path, int& height, int& width);

}  // namespace waft
