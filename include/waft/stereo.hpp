// waft-stereo, the public C++ API: WAFT-Stereo stereo matching on any OpenCL device.
//
//   auto model = waft::stereo::Model::load("DAv2S-4.pth", {"DAv2S-4.yaml"});
//   waft::stereo::Engine engine(model);                  // default device: first GPU, else CPU
//   auto left = waft::stereo::load_image("left.png"), right =
//   waft::stereo::load_image("right.png"); waft::stereo::Result r = engine.run(left, right);   //
//   r.disparity: H x W, in pixels waft::stereo::write_disparity("disp.pfm", r.height, r.width,
//   r.disparity);
//
// Every failure throws waft::Error with a message naming the file, key, flag or OpenCL status at
// fault. A Model is host-side and may be shared by several engines; an Engine owns its device
// resources and is used from one thread at a time (run engines in parallel, one per thread).
// Images are [H, W, 3] RGB float values 0..255, row-major; disparities [H, W] float pixels.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "waft/error.hpp"
#include "waft/export.h"

namespace waft::stereo {

// "0.1.0"
WAFT_API const char* version();

// ---- devices -------------------------------------------------------------------------------

struct DeviceDescription {
  int index = 0;  // what EngineOptions::device (and --device) accepts
  std::string platform, platform_version, name, vendor, type;  // type: "CPU", "GPU", "other"
  std::string version, driver_version, opencl_c_version;
  unsigned compute_units = 0;
  uint64_t global_mem_bytes = 0, max_alloc_bytes = 0, local_mem_bytes = 0;
  bool local_mem_dedicated = false;
  size_t max_work_group_size = 0;
  bool fp16 = false, subgroups = false;
  std::string kernel_styles;  // the kernel variants the engine picks for it
  // PoCL's CPU device only: whether its worker threads are pinned, one to each CPU, and why
  // (else empty).
  std::string worker_threads;
  // Kernel choices measured on this device and stored (WAFT_TUNE, `waft-stereo tune`), one line
  // each, e.g. "gemm n=1152 k=384: 6x64 (7.2 ms; heuristic 8x32 7.7 ms)"; and their file.
  std::vector<std::string> tuned;
  std::string tuning_file;
};

// Every OpenCL device of every platform; empty when no ICD is installed.
WAFT_API std::vector<DeviceDescription> devices();

// ---- models --------------------------------------------------------------------------------

struct ModelOptions {
  std::string config;  // the official YAML; empty: a converted file's metadata, else defaults
  std::optional<int> iterations;   // regression iterations (default: len(TASK) of the config)
  std::optional<double> max_disp;  // MAX_DISP
  std::optional<double> lora_alpha;
};

// A checkpoint read on the host (official .pth with peft LoRA keys, or a converted
// .safetensors): LoRA merged, configuration resolved. Cheap to copy (shared, immutable).
class WAFT_API Model {
 public:
  static Model load(const std::string& path, const ModelOptions& options = {});
  // An official architecture ("dav2s-4", "dav2b-4", "dav2l-5") with seeded random weights: for
  // benchmarks and tuning without a download (the disparity means nothing).
  static Model official_architecture(const std::string& name, unsigned seed = 1);

  std::string name() const;  // "DAv2S-4" when the shapes match an official model, else ""
  int iterations() const;
  double max_disp() const;
  size_t parameters() const;
  std::string format() const;  // "pth" or "safetensors"
  size_t tensors() const;      // after the LoRA merge
  int lora_modules_merged() const;
  int lora_rank() const;
  double lora_alpha() const;
  std::vector<std::string> notices() const;   // defaults that were used
  std::vector<std::string> warnings() const;  // config and shapes that disagree
  std::string describe() const;               // the multi-line summary of `waft-stereo info`
  // Merged weights in float32 (or float16) with the resolved configuration in the metadata,
  // written through a temporary file (no partial output on failure).
  void save_safetensors(const std::string& path, bool half = false) const;

  struct Impl;

 private:
  friend class Engine;
  std::shared_ptr<const Impl> impl_;
};

// ---- engines -------------------------------------------------------------------------------

// Storage of weights and activations on the device. F16 stores them as IEEE half (vload_half /
// vstore_half, core OpenCL 1.2: every device has it) and computes in float: half the device memory
// and memory traffic, at a small cost in accuracy (bench/RESULTS.md states it).
enum class Precision { F32, F16 };
// "f32" / "f16" (also "float32", "float16", "half"); throws naming the value otherwise.
WAFT_API Precision parse_precision(const std::string& name);
WAFT_API const char* precision_name(Precision p);

struct EngineOptions {
  std::string device;  // index or case-insensitive name substring; "": WAFT_DEVICE, else the
                       // first GPU, else the first CPU device
  int tile_height = 0, tile_width = 0;  // overlapping tiles (multiples of 16); 0: whole input
  std::vector<double> scales;           // coarse-to-fine factors in (0, 1]; empty: {1}
  double max_device_mib = 0;  // memory to plan for (0: 90 % of the device's); inputs that do
                              // not fit are tiled automatically (a notice in Result::notices)
  bool profile = true;        // per-stage device timings (OpenCL events)
  Precision precision = Precision::F32;  // storage of weights and activations
};

struct StageTime {
  std::string name;  // "encoder", "classification", "iteration 1", ..., "output"
  double ms = 0;     // device time
};

struct Result {
  int height = 0, width = 0;
  std::vector<float> disparity;                // [H, W], pixels
  std::vector<float> uncertainty;              // [H, W], 0..1 (needs >= 1 iteration)
  std::vector<std::vector<float>> iterations;  // each iteration's disparity (untiled runs)
  int iterations_run = 0;                      // fewer than configured under a budget
  std::vector<StageTime> stages;               // untiled, profiled runs
  double latency_ms = 0;                       // wall time of the run call
  std::vector<std::string> notices;            // e.g. automatic tiling
};

struct RunOptions {
  // Warm start (video): the previous frame's [H, W] disparity replaces the classification step.
  const std::vector<float>* disparity_init = nullptr;
  // Stop iterating when the next iteration would exceed this wall time (0: no budget).
  double budget_ms = 0;
  // Called after each iteration with its disparity; return false to stop there.
  std::function<bool(int iteration, const std::vector<float>& disparity)> on_iteration;
};

struct Plan {
  bool tiled = false;
  int tile_height = 0, tile_width = 0;
  std::vector<int> tiles_per_level;                    // one entry per scale
  size_t kernels = 0;                                  // launches of one (untiled) inference
  size_t peak_device_bytes = 0, sum_device_bytes = 0;  // activations: planned, and without reuse
  double build_ms = 0;
};

struct Image;

class WAFT_API Engine {
 public:
  explicit Engine(const Model& model, const EngineOptions& options = {});
  ~Engine();
  Engine(Engine&&) noexcept;
  Engine& operator=(Engine&&) noexcept;

  const DeviceDescription& device() const;
  const Model& model() const;
  // Builds (once) the graphs for an input of this size, so the first run is not slowed by it;
  // warm_start: also the graph that starts from RunOptions::disparity_init (video).
  Plan prepare(int height, int width, bool warm_start = false);

  Result run(const float* left, const float* right, int height, int width,
             const RunOptions& options = {});
  Result run(const Image& left, const Image& right, const RunOptions& options = {});

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// ---- images and disparity files ------------------------------------------------------------

struct Image {
  int height = 0, width = 0;
  std::vector<float> rgb;            // [H, W, 3], 0..255
  std::vector<std::string> notices;  // conversions applied (gray -> RGB, 16 -> 8 bit, ...)
};

// PNG, JPEG, ... through OpenCV; gray, RGBA and 16-bit images are converted with a notice.
WAFT_API Image load_image(const std::string& path);

// [H, W] float values by extension: .pfm (Middlebury, float32), .npy (float32), .png (16-bit,
// value x 256, the KITTI convention). Written through a temporary file.
WAFT_API void write_disparity(const std::string& path, int height, int width,
                              const std::vector<float>& values);
// Reads .pfm, .npy or 16-bit KITTI .png (value / 256; 0 stays 0).
WAFT_API std::vector<float> read_disparity(const std::string& path, int& height, int& width);

// The turbo colour map of [H, W] values from lo to hi (lo >= hi: their own range); returns the
// range used.
WAFT_API std::pair<float, float> write_colormap(const std::string& path, int height, int width,
                                                const std::vector<float>& values, float lo = 0,
                                                float hi = 0);

// ---- depth and point clouds ----------------------------------------------------------------

// The official K.txt: a line with the 3x3 intrinsics (row-major), a line with the baseline (m).
struct Calibration {
  double K[9] = {0};
  double baseline = 0;
  double fx() const { return K[0]; }
  double fy() const { return K[4]; }
  double cx() const { return K[2]; }
  double cy() const { return K[5]; }
};

WAFT_API Calibration read_calibration(const std::string& path);

// depth = fx * baseline / disparity (metres), 0 where there is none: where the match in the
// right image falls outside it (x - d < 0; the official demo sets such disparities to infinity,
// giving depth 0) and where the disparity is not positive (no finite positive depth).
WAFT_API std::vector<float> disparity_to_depth(int height, int width,
                                               const std::vector<float>& disparity,
                                               const Calibration& calib);

// A coloured point cloud (binary little-endian PLY, float x y z, uchar red green blue) of the
// pixels whose depth is in (0, z_far], back-projected with K. Returns the number of points.
WAFT_API size_t write_point_cloud(const std::string& path, int height, int width,
                                  const std::vector<float>& depth, const std::vector<float>& rgb,
                                  const Calibration& calib, double z_far = 10);

// ---- evaluation ----------------------------------------------------------------------------

enum class Dataset { Middlebury, ETH3D, KITTI2012, KITTI2015 };

// "middlebury", "eth3d", "kitti2012", "kitti2015" (throws on anything else).
WAFT_API Dataset parse_dataset(const std::string& name);

struct Sample {
  std::string name;         // scene (Middlebury, ETH3D) or frame ("000000_10", KITTI)
  std::string left, right;  // images
  std::string gt_all;       // ground truth of all pixels (PFM, or KITTI disp_occ PNG)
  std::string gt_noc;       // KITTI: disp_noc PNG (non-occluded ground truth); else ""
  std::string mask_noc;     // Middlebury, ETH3D: mask0nocc.png (255: non-occluded); else ""
};

// The pairs of a dataset in its standard layout under root, sorted by name. split: Q, H or F
// (Middlebury only; default F). Throws naming the folder that was expected.
WAFT_API std::vector<Sample> find_samples(Dataset dataset, const std::string& root,
                                          const std::string& split = "");

// The official tile size of the evaluation configs (480x640 for ETH3D and KITTI; none for
// Middlebury): {0, 0} for none.
WAFT_API std::pair<int, int> default_eval_tile(Dataset dataset);

struct GroundTruth {
  int height = 0, width = 0;
  std::vector<float> disparity;
  std::vector<uint8_t> valid_all, valid_noc;  // 1 where the pixel counts
};

// valid = 0 < gt < 1000 (and mask == 255, or the KITTI noc ground truth > 0, for noc).
WAFT_API GroundTruth load_ground_truth(const Sample& sample);

// Metrics of one image over the pixels where valid != 0. BP-X: percentage of pixels with
// error > X px. D1 counts pixels with error > 3 px and > 5 % of the ground truth (pooled over a
// dataset by evaluate(); d1 here is this image's own percentage).
struct Metrics {
  double epe = 0, bp05 = 0, bp1 = 0, bp2 = 0, bp4 = 0, d1 = 0, rmse = 0;
  size_t valid = 0, d1_outliers = 0;
};

WAFT_API Metrics image_metrics(const std::vector<float>& prediction, const GroundTruth& gt,
                               const std::vector<uint8_t>& valid);

// The authors' aggregation: EPE, BP-X and RMSE averaged over images (images without a valid
// pixel are skipped), D1 pooled over all valid pixels of all images.
WAFT_API Metrics aggregate_metrics(const std::vector<Metrics>& per_image);

}  // namespace waft::stereo
