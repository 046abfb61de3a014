// The official large-input modes on top of WaftGraph: inference(size=tile, factor=scale) and
// heirarchical_inference(size, factor_list), all on the device. Each level resizes the pair by
// its factor, pads it up to the tile (raw zeros, before normalisation, as the official Padder
// with size=), runs one tile graph (built once, replayed per tile) with the tile origin written
// before each tile, blends every output with the official Gaussian window, normalises by the
// summed window, crops the padding, resizes back to the input size and divides disparities by
// the factor. A level after the first starts from the previous level's disparity (warm start).
#pragma once

#include <memory>
#include <optional>
#include <vector>

#include "model/waft.hpp"

namespace waft {

struct InferenceOptions {
  int tile_h = 0, tile_w = 0;   // 0: no tiling; else positive multiples of 16
  std::vector<double> factors;  // coarse to fine, each in (0, 1]; empty: {1}
  bool profile = true;
  // Blend and return every iteration's outputs (the official inference() does); false keeps
  // only the last iteration's, so full-resolution buffers stay few at high resolution.
  bool all_iterations = false;
};

class Inference {
 public:
  // Builds every graph for an input of height x width. Throws waft::Error on a tile that is
  // not a positive multiple of 16, factors outside (0, 1] or not increasing, or an input that
  // scales to nothing.
  Inference(WaftModel& model, int height, int width, InferenceOptions options);
  ~Inference();

  // [H, W, 3] RGB 0..255 each; disp_init: an optional full-resolution [H, W] start (video warm
  // starts; needs the Inference built with warm = true).
  WaftOutputs run(const std::vector<float>& left, const std::vector<float>& right);

  int tiles_per_level(size_t level) const;
  size_t levels() const;
  // Largest activation arena among the graphs (what bounds device memory), and the sum.
  size_t peak_device_bytes() const;

 private:
  struct Level;
  WaftModel& model_;
  int height_, width_;
  InferenceOptions options_;
  std::vector<std::unique_ptr<Level>> levels_;
};

// A tile (multiples of 16) whose graph fits `budget_bytes` of activations plus the weights,
// when the whole input at `factor` does not; {0, 0} when it does. Plans graphs, allocates
// nothing. Throws when not even a 32x32 tile fits.
std::pair<int, int> fit_tile(WaftModel& model, int height, int width, double factor,
                             size_t budget_bytes);

// Tile origins along one dimension, as the official loop: from 0 in steps of tile - 16 while
// below the padded size, each moved back to end at the far edge when it would cross it. The
// loop can visit the last origin twice; each origin comes with its count.
std::vector<std::pair<int, int>> tile_origins(int size, int tile);

}  // namespace waft
