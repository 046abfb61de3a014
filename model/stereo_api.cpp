// The public C++ API (include/waft/stereo.hpp) over the engine: Model wraps a HostModel, Engine
// a device, its WaftModel (weights uploaded once) and the graphs of the last input size.
#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <opencv2/imgcodecs.hpp>

#include "host/device.hpp"
#include "host/error.hpp"
#include "host/image_io.hpp"
#include "host/npy.hpp"
#include "host/tuning.hpp"
#include "host/tuning_db.hpp"
#include "host/weights.hpp"
#include "model/arch.hpp"
#include "model/inference.hpp"
#include "model/waft.hpp"
#include "waft/stereo.hpp"

namespace waft::stereo {

const char* version() {
  return "0.1.0";
}

namespace {

DeviceDescription describe(const DeviceInfo& d) {
  DeviceDescription o;
  o.index = d.index;
  o.platform = d.platform_name;
  o.platform_version = d.platform_version;
  o.name = d.name;
  o.vendor = d.vendor;
  o.type = d.type_name();
  o.version = d.version;
  o.driver_version = d.driver_version;
  o.opencl_c_version = d.opencl_c_version;
  o.compute_units = d.compute_units;
  o.global_mem_bytes = d.global_mem_bytes;
  o.max_alloc_bytes = d.max_alloc_bytes;
  o.local_mem_bytes = d.local_mem_bytes;
  o.local_mem_dedicated = d.local_mem_is_dedicated;
  o.max_work_group_size = d.max_work_group_size;
  o.fp16 = d.fp16;
  o.subgroups = d.subgroups;
  const Tuning tuning = Tuning::for_device(d);
  o.kernel_styles = tuning.describe();
  o.worker_threads = pocl_worker_threads(d);
  if (tune_mode() != TuneMode::Off) {
    TuningDb db(d, ProgramCache::default_dir());
    o.tuning_file = db.path();
    // Those a first use takes (entries measured against a former heuristic are measured again).
    const nlohmann::json entries = db.entries(&tuning);
    for (auto it = entries.begin(); it != entries.end(); ++it)
      o.tuned.push_back(it.key() + ": " + describe_choice(it.value()));
  }
  return o;
}

double ms_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count();
}

std::string lower_extension(const std::string& path) {
  std::string e = std::filesystem::path(path).extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return std::tolower(c); });
  return e;
}

}  // namespace

std::vector<DeviceDescription> devices() {
  std::vector<DeviceDescription> out;
  for (const auto& d : list_devices()) out.push_back(describe(d));
  return out;
}

// ---- Model ---------------------------------------------------------------------------------

struct Model::Impl {
  HostModel host;
};

Model Model::official_architecture(const std::string& name, unsigned seed) {
  const ArchSpec spec = official_arch(name);
  auto impl = std::make_shared<Impl>();
  TensorMap w = random_weights(spec, seed);
  impl->host.config = resolve_config(w, nullptr, Overrides{}, arch_metadata(spec), 0);
  impl->host.weights = std::make_shared<const TensorMap>(std::move(w));
  impl->host.format = "random";
  Model m;
  m.impl_ = std::move(impl);
  return m;
}

Model Model::load(const std::string& path, const ModelOptions& options) {
  LoadOptions lo;
  lo.config_path = options.config;
  lo.overrides.iters = options.iterations;
  lo.overrides.max_disp = options.max_disp;
  lo.overrides.lora_alpha = options.lora_alpha;
  if (options.iterations && (*options.iterations < 0 || *options.iterations > 64))
    throw Error("iterations must be from 0 to 64, got " + std::to_string(*options.iterations));
  if (options.max_disp && !(*options.max_disp > 0)) throw Error("max_disp must be positive");
  auto impl = std::make_shared<Impl>();
  impl->host = load_host_model(path, lo);
  Model m;
  m.impl_ = std::move(impl);
  return m;
}

std::string Model::name() const {
  return impl_->host.config.name;
}
int Model::iterations() const {
  return impl_->host.config.iters;
}
double Model::max_disp() const {
  return impl_->host.config.max_disp;
}
size_t Model::parameters() const {
  return impl_->host.config.parameters;
}
std::string Model::format() const {
  return impl_->host.format;
}
size_t Model::tensors() const {
  return impl_->host.weights->size();
}
int Model::lora_modules_merged() const {
  return impl_->host.lora.merged;
}
int Model::lora_rank() const {
  return impl_->host.lora.rank;
}
double Model::lora_alpha() const {
  return impl_->host.lora_alpha;
}
std::vector<std::string> Model::notices() const {
  return impl_->host.config.notices;
}
std::vector<std::string> Model::warnings() const {
  return impl_->host.config.warnings;
}
std::string Model::describe() const {
  return impl_->host.config.describe();
}

void Model::save_safetensors(const std::string& path, bool half) const {
  waft::save_safetensors(path, *impl_->host.weights, impl_->host.config.to_metadata(), half);
}

// ---- Engine --------------------------------------------------------------------------------

struct Engine::Impl {
  Model model;
  EngineOptions options;
  std::shared_ptr<Device> device;
  DeviceDescription description;
  std::shared_ptr<WaftModel> net;
  // The graphs of the last input size (a new size replaces them, so an evaluation over images
  // of many sizes does not accumulate device memory).
  int height = 0, width = 0;
  std::unique_ptr<WaftGraph> graph, warm_graph;
  std::unique_ptr<Inference> inference;
  Plan plan;
  std::vector<std::string> notices;

  Result run(const std::vector<float>& l, const std::vector<float>& r, int height, int width,
             const RunOptions& options, std::chrono::steady_clock::time_point t);

  // The warm-start graph of the current (untiled) size, built on first use.
  WaftGraph& warm_graph_for(int h, int w) {
    if (inference)
      throw Error("warm starts work on untiled, unscaled inputs only (this input is " +
                  std::string(plan.tiled ? "tiled" : "scaled") + ")");
    if (!warm_graph) {
      WaftGraphOptions wo;
      wo.disp_init = true;
      wo.profile = options.profile;
      warm_graph = std::make_unique<WaftGraph>(*net, h, w, wo);
    }
    return *warm_graph;
  }

  void build(int h, int w) {
    if (h == height && w == width && (graph || inference)) return;
    if (h < 1 || w < 1 || h > 65536 || w > 65536)
      throw Error("input size " + std::to_string(w) + "x" + std::to_string(h) + " out of range");
    graph.reset();
    warm_graph.reset();
    inference.reset();
    notices.clear();
    height = width = 0;
    const auto t = std::chrono::steady_clock::now();
    InferenceOptions io;
    io.tile_h = options.tile_height;
    io.tile_w = options.tile_width;
    io.factors = options.scales.empty() ? std::vector<double>{1.0} : options.scales;
    io.profile = options.profile;
    const size_t budget = options.max_device_mib > 0
                              ? size_t(options.max_device_mib * 1048576.0)
                              : size_t(double(device->info().global_mem_bytes) * 0.9);
    if (io.tile_h == 0) {
      const auto [th, tw] = fit_tile(*net, h, w, io.factors.back(), budget);
      if (th) {
        char buf[200];
        std::snprintf(buf, sizeof buf,
                      "the whole input needs more than %.0f MiB of device memory: using %dx%d "
                      "tiles (--tile to choose)",
                      budget / 1048576.0, th, tw);
        notices.push_back(buf);
        io.tile_h = th;
        io.tile_w = tw;
      }
    }
    plan = Plan{};
    if (io.tile_h || io.factors.size() > 1 || io.factors[0] != 1.0) {
      inference = std::make_unique<Inference>(*net, h, w, io);
      plan.tiled = io.tile_h != 0;
      plan.tile_height = io.tile_h;
      plan.tile_width = io.tile_w;
      for (size_t l = 0; l < inference->levels(); ++l)
        plan.tiles_per_level.push_back(inference->tiles_per_level(l));
      plan.peak_device_bytes = inference->peak_device_bytes();
      plan.sum_device_bytes = plan.peak_device_bytes;
    } else {
      WaftGraphOptions go;
      go.profile = options.profile;
      graph = std::make_unique<WaftGraph>(*net, h, w, go);
      plan.tiles_per_level = {1};
      plan.kernels = graph->graph().nodes().size();
      plan.peak_device_bytes = graph->graph().memory_plan().peak_bytes;
      plan.sum_device_bytes = graph->graph().memory_plan().sum_bytes;
    }
    plan.build_ms = ms_since(t);
    height = h;
    width = w;
  }
};

Engine::Engine(const Model& model, const EngineOptions& options) : impl_(std::make_unique<Impl>()) {
  if (options.tile_height < 0 || options.tile_width < 0 ||
      (options.tile_height == 0) != (options.tile_width == 0))
    throw Error("tile size must give both a height and a width (or neither)");
  if (options.tile_height && (options.tile_height <= 16 || options.tile_width <= 16 ||
                              options.tile_height % 16 || options.tile_width % 16))
    throw Error("tile " + std::to_string(options.tile_height) + "x" +
                std::to_string(options.tile_width) +
                ": tiles must be multiples of 16 larger than 16");
  for (size_t i = 0; i < options.scales.size(); ++i)
    if (!(options.scales[i] > 0 && options.scales[i] <= 1) ||
        (i && !(options.scales[i] > options.scales[i - 1])))
      throw Error("scales must lie in (0, 1] and increase (coarse to fine)");
  if (!(options.max_device_mib >= 0)) throw Error("max_device_mib must not be negative");
  impl_->model = model;
  impl_->options = options;
  impl_->device = Device::open(options.device);
  impl_->description = describe(impl_->device->info());
  const HostModel& h = model.impl_->host;
  impl_->net = std::make_shared<WaftModel>(impl_->device, h.weights, h.config);
  impl_->net->set_storage(options.precision == Precision::F16 ? DType::F16 : DType::F32);
}

Precision parse_precision(const std::string& name) {
  std::string s;
  for (char c : name) s += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (s == "f32" || s == "float32" || s == "float" || s == "fp32") return Precision::F32;
  if (s == "f16" || s == "float16" || s == "half" || s == "fp16") return Precision::F16;
  throw Error("precision '" + name + "': expected f32 or f16");
}

const char* precision_name(Precision p) {
  return p == Precision::F16 ? "f16" : "f32";
}

Engine::~Engine() = default;
Engine::Engine(Engine&&) noexcept = default;
Engine& Engine::operator=(Engine&&) noexcept = default;

const DeviceDescription& Engine::device() const {
  return impl_->description;
}
const Model& Engine::model() const {
  return impl_->model;
}

Plan Engine::prepare(int height, int width, bool warm_start) {
  impl_->build(height, width);
  if (warm_start) impl_->warm_graph_for(height, width);
  return impl_->plan;
}

// One inference on [H, W, 3] images already in vectors (the Image overload passes its own: no
// copy); t is when the caller's run began, for the latency.
Result Engine::Impl::run(const std::vector<float>& l, const std::vector<float>& r, int height,
                         int width, const RunOptions& options,
                         std::chrono::steady_clock::time_point t) {
  Impl& m = *this;
  m.build(height, width);
  const bool anytime = options.budget_ms > 0 || bool(options.on_iteration);
  if (options.budget_ms < 0) throw Error("run: budget_ms must not be negative");
  if (options.disparity_init && options.disparity_init->size() != size_t(height) * width)
    throw Error("run: the initial disparity has " + std::to_string(options.disparity_init->size()) +
                " values, the input " + std::to_string(size_t(height) * width));
  WaftOutputs out;
  WaftGraph* used = nullptr;
  if (m.inference) {
    if (anytime || options.disparity_init)
      throw Error(
          "run: warm starts and iteration budgets work on untiled, unscaled inputs only (this "
          "input is " +
          std::string(m.plan.tiled ? "tiled" : "scaled") + ")");
    out = m.inference->run(l, r);
  } else {
    used = m.graph.get();
    if (options.disparity_init) {
      used = &m.warm_graph_for(height, width);
    }
    if (anytime) {
      AnytimeOptions ao;
      ao.budget_ms = options.budget_ms;
      ao.on_iteration = options.on_iteration;
      out = used->run_anytime(l, r, options.disparity_init, ao);
    } else {
      out = used->run(l, r, options.disparity_init);
    }
  }
  Result res;
  res.height = out.height;
  res.width = out.width;
  res.disparity = std::move(out.disparity);
  res.uncertainty = std::move(out.uncertainty);
  res.iterations = std::move(out.iter_disparity);
  res.iterations_run = out.iterations;
  if (used && m.options.profile)
    for (const auto& [name, ms] : used->stage_timings()) res.stages.push_back({name, ms});
  res.notices = m.notices;
  res.latency_ms = ms_since(t);
  return res;
}

Result Engine::run(const float* left, const float* right, int height, int width,
                   const RunOptions& options) {
  if (!left || !right) throw Error("run: no image data (null pointer)");
  if (height < 1 || width < 1 || height > 65536 || width > 65536)
    throw Error("input size " + std::to_string(width) + "x" + std::to_string(height) +
                " out of range");
  const auto t = std::chrono::steady_clock::now();
  const size_t n = size_t(height) * width * 3;
  return impl_->run(std::vector<float>(left, left + n), std::vector<float>(right, right + n),
                    height, width, options, t);
}

Result Engine::run(const Image& left, const Image& right, const RunOptions& options) {
  if (left.height != right.height || left.width != right.width)
    throw Error("the images differ in size: left is " + std::to_string(left.width) + "x" +
                std::to_string(left.height) + ", right is " + std::to_string(right.width) + "x" +
                std::to_string(right.height));
  const size_t n = size_t(left.height) * left.width * 3;
  if (left.rgb.size() != n || right.rgb.size() != n)
    throw Error("run: an image holds " + std::to_string(left.rgb.size()) + " values, not H*W*3");
  return impl_->run(left.rgb, right.rgb, left.height, left.width, options,
                    std::chrono::steady_clock::now());
}

// ---- images and files ----------------------------------------------------------------------

Image load_image(const std::string& path) {
  RgbImage i = load_rgb(path);
  Image o;
  o.height = i.height;
  o.width = i.width;
  o.rgb = std::move(i.data);
  o.notices = std::move(i.notices);
  return o;
}

void write_disparity(const std::string& path, int height, int width,
                     const std::vector<float>& values) {
  if (height < 1 || width < 1 || values.size() != size_t(height) * width)
    throw Error(path + ": " + std::to_string(values.size()) + " values do not make a " +
                std::to_string(width) + "x" + std::to_string(height) + " map");
  waft::write_disparity(path, height, width, values);
}

std::vector<float> read_disparity(const std::string& path, int& height, int& width) {
  if (!std::filesystem::exists(path)) throw Error(path + ": no such file");
  const std::string e = lower_extension(path);
  if (e == ".pfm") return read_pfm(path, height, width);
  if (e == ".npy") {
    NpyArray a = read_npy(path);
    if (a.shape.size() != 2) throw Error(path + ": expected a 2-d array (H x W)");
    height = int(a.shape[0]);
    width = int(a.shape[1]);
    return std::move(a.data);
  }
  if (e == ".png") {
    const cv::Mat m = read_image_checked(path, cv::IMREAD_ANYDEPTH | cv::IMREAD_GRAYSCALE);
    if (m.depth() != CV_16U || m.channels() != 1)
      throw Error(path + ": a disparity PNG must be 16-bit with one channel (KITTI)");
    height = m.rows;
    width = m.cols;
    std::vector<float> out(size_t(height) * width);
    for (int y = 0; y < height; ++y)
      for (int x = 0; x < width; ++x) out[size_t(y) * width + x] = m.at<uint16_t>(y, x) / 256.f;
    return out;
  }
  throw Error(path + ": unsupported extension (use .pfm, .npy or a 16-bit .png)");
}

std::pair<float, float> write_colormap(const std::string& path, int height, int width,
                                       const std::vector<float>& values, float lo, float hi) {
  if (height < 1 || width < 1 || values.size() != size_t(height) * width)
    throw Error(path + ": values do not make a " + std::to_string(width) + "x" +
                std::to_string(height) + " map");
  return waft::write_colormap(path, height, width, values, lo, hi);
}

}  // namespace waft::stereo
