// The WAFT-Stereo network on the engine: weights loaded once (LoRA merged, repacked per graph
// into a shared constant pool), and one graph per input size, built once and replayed.
#pragma once

#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "host/graph.hpp"
#include "host/weights.hpp"
#include "model/config.hpp"

namespace waft {

struct LoadOptions {
  std::string config_path;  // official YAML; empty: metadata of a converted file, else defaults
  Overrides overrides;
};

// A checkpoint read on the host: LoRA merged, configuration resolved, every value checked
// finite. Device-independent, so several engines (devices, threads) share one copy.
struct HostModel {
  std::shared_ptr<const TensorMap> weights;
  ModelConfig config;
  std::string format;     // "pth" or "safetensors"
  LoraMergeReport lora;   // modules merged and their rank
  double lora_alpha = 0;  // the alpha they were merged with
};

// Reads .pth or .safetensors (and the YAML of options.config_path). Throws waft::Error naming
// the file, the key or the tensor at fault.
HostModel load_host_model(const std::string& path, const LoadOptions& options = {});

class WaftModel {
 public:
  // Reads .pth or .safetensors, merges LoRA, resolves the configuration.
  static std::shared_ptr<WaftModel> load(std::shared_ptr<Device> device, const std::string& path,
                                         const LoadOptions& options = {});
  WaftModel(std::shared_ptr<Device> device, TensorMap merged, ModelConfig config);
  // Shares the host weights of a HostModel (no copy).
  WaftModel(std::shared_ptr<Device> device, std::shared_ptr<const TensorMap> merged,
            ModelConfig config);

  const ModelConfig& config() const { return config_; }
  ModelConfig& mutable_config() { return config_; }
  const TensorMap& weights() const { return *weights_; }
  // The tensor `name`, checked against the expected dims (empty: any). Throws naming it.
  const HostTensor& weight(const std::string& name, const std::vector<int64_t>& dims = {}) const;
  std::shared_ptr<Device> device() const { return device_; }
  std::shared_ptr<ConstantPool> constants() const { return constants_; }
  // Storage of the weights on the device and of every graph built from this model (F16: half
  // storage, float arithmetic). Set before the first graph: the uploaded weights carry it.
  DType storage() const { return storage_; }
  void set_storage(DType storage);
  // GraphOptions for a graph of this model: its storage and its shared constants.
  GraphOptions graph_options(bool profile) const;

 private:
  std::shared_ptr<Device> device_;
  std::shared_ptr<const TensorMap> weights_;
  ModelConfig config_;
  DType storage_ = DType::F32;
  std::shared_ptr<ConstantPool> constants_ = std::make_shared<ConstantPool>();
};

// Host-side results, channels-last, cropped to the input size H x W.
struct WaftOutputs {
  int height = 0, width = 0;
  std::vector<float> disparity;                      // [H, W]: the final disparity
  std::vector<float> uncertainty;                    // [H, W]: softmax(info_T[0:2])[0] (T > 0)
  std::vector<std::vector<float>> iter_disparity;    // T x [H, W]
  std::vector<std::vector<float>> iter_info;         // T x [H, W, 4]
  std::vector<std::vector<float>> iter_uncertainty;  // T x [H, W]
  std::vector<float> init_logits;                    // [H, W, bins] (when requested)
  int iterations = 0;  // regression steps run (anytime runs may stop early)
};

// Anytime inference: a callback after every regression iteration with that iteration's
// full-resolution disparity [H, W] (return false to stop there), and a latency budget: the next
// iteration is skipped when the time spent plus one iteration's measured cost would exceed it.
struct AnytimeOptions {
  std::function<bool(int iteration, const std::vector<float>& disparity)> on_iteration;
  double budget_ms = 0;              // 0: no budget
  std::function<double()> clock_ms;  // injectable for tests; default: steady clock
};

// The budget rule alone: with `elapsed_ms` spent and iterations costing `iteration_ms`, does
// one more fit in `budget_ms`? (At least one iteration always runs.)
inline bool next_iteration_fits(double elapsed_ms, double iteration_ms, double budget_ms) {
  return budget_ms <= 0 || elapsed_ms + iteration_ms <= budget_ms;
}

struct WaftGraphOptions {
  bool keep_intermediates = false;  // mark the named intermediates as outputs (for parity tests)
  bool read_init_logits = false;    // read `init` back (bins x H x W: large)
  bool profile = true;
  // Warm start: an input "disp_init" [1, H, W, 1] (full-resolution disparity, as the official
  // forward's disp_init) replaces the classification estimate; the classification step is not
  // built. Its values are multiplied by disp_init_scale first (1 unless a caller scales).
  bool disp_init = false;
  float disp_init_scale = 1.f;
  bool compile = true;  // false: describe and plan only (graph().plan()), allocate nothing
};

class WaftGraph {
 public:
  WaftGraph(WaftModel& model, int height, int width, WaftGraphOptions options = {});

  // left/right: [H, W, 3] RGB values 0..255 (disp_init: [H, W] when the graph has a warm start).
  // Enqueues everything, waits once, reads the outputs.
  WaftOutputs run(const std::vector<float>& left, const std::vector<float>& right,
                  const std::vector<float>* disp_init = nullptr);

  // The same, one iteration at a time (a host wait after each: the callback gets the
  // disparity), stopping early on the callback's word or the budget.
  WaftOutputs run_anytime(const std::vector<float>& left, const std::vector<float>& right,
                          const std::vector<float>* disp_init, const AnytimeOptions& options);

  // The graph's tensors, for pipelines that feed and read it on the device (tiled inference).
  TensorId left_input() const { return left_; }
  TensorId right_input() const { return right_; }
  TensorId disp_init_input() const { return disp_init_; }
  TensorId disparity() const { return disparity_; }
  // kNoTensor unless read_init_logits or no iteration (the logits are not computed otherwise).
  TensorId init_logits() const { return init_; }
  const std::vector<TensorId>& iter_disparity() const { return iter_disp_; }
  const std::vector<TensorId>& iter_info() const { return iter_info_; }

  Graph& graph() { return graph_; }
  int height() const { return height_; }
  int width() const { return width_; }
  // Named intermediates (the fixture names: pos_embed, enc_feat0..3, fmap1, fmap2, net,
  // prop_hidden, disp_soft_argmax, iter0_warped_fmap2, ...); kNoTensor when absent.
  TensorId intermediate(const std::string& name) const;
  // The stage of each node ("encoder", "classification", "iteration 1", ..., "output").
  const std::vector<std::string>& node_stages() const { return stages_; }
  // Device time of the last run per stage, in graph order (requires profiling).
  std::vector<std::pair<std::string, double>> stage_timings() const;

 private:
  WaftModel& model_;
  WaftGraphOptions options_;
  int height_, width_;
  Graph graph_;
  TensorId left_ = kNoTensor, right_ = kNoTensor, disp_init_ = kNoTensor;
  TensorId disparity_ = kNoTensor, uncertainty_ = kNoTensor, init_ = kNoTensor;
  std::vector<TensorId> iter_disp_, iter_info_, iter_unc_;
  std::map<std::string, TensorId> named_;
  std::vector<std::string> stages_;       // per node
  std::vector<std::string> stage_names_;  // in build order
  double last_iteration_ms_ = 0;          // measured by the last anytime run
  std::vector<size_t> iteration_begin_;   // first node of iteration t (T + 1 entries)
  friend class WaftBuilder;
};

}  // namespace waft
