// waft-bench: latency of WAFT-Stereo inference on one OpenCL device, end to end, per stage
// (encoder, classification, each regression iteration, output) and per kernel family, with the
// memory plan and the build costs reported apart from inference. --arch builds an official
// architecture with seeded random weights in memory (latency does not depend on the values).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "host/device.hpp"
#include "model/arch.hpp"
#include "model/waft.hpp"

using namespace waft;

namespace {

const char* kUsage = R"(waft-bench: WAFT-Stereo latency on an OpenCL device

Usage:
  waft-bench (--arch dav2s-4|dav2b-4|dav2l-5 | --weights MODEL [--config CFG]) --size HxW
             [--iters T] [--warmup N] [--repeat N] [--device SPEC] [--json FILE]

  --arch NAME     an official architecture with seeded random weights (no download)
  --weights FILE  a checkpoint (.pth or .safetensors), with --config its YAML
  --size HxW      input size, e.g. 544x960
  --iters T       regression iterations (default: the architecture's)
  --warmup N      untimed runs first (default 1)
  --repeat N      timed runs; medians are reported (default 3)
  --device SPEC   device index or name substring (default: WAFT_DEVICE, first GPU, first CPU)
  --json FILE     also write the results as JSON (keys: device, size, iters, total_ms
                  {median,min,max}, stages [{name,ms}], iterations [{index,ms}], kernels
                  [{family,ms,gflops}], peak_device_bytes, ...)
)";

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

int to_int(const std::string& flag, const std::string& s, int lo) {
  char* end = nullptr;
  const long v = std::strtol(s.c_str(), &end, 10);
  if (s.empty() || *end || v < lo || v > 1000000)
    throw Error(flag + " expects an integer >= " + std::to_string(lo) + ", got '" + s + "'");
  return static_cast<int>(v);
}

double ms_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count();
}

}  // namespace

int main(int argc, char** argv) {
  try {
    std::string arch, weights, config, device, json_path;
    int H = 0, W = 0, warmup = 1, repeat = 3, iters = -1;
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      auto value = [&]() -> std::string {
        if (i + 1 >= argc) throw Error(a + " needs a value");
        return argv[++i];
      };
      if (a == "--help" || a == "-h") {
        std::fputs(kUsage, stdout);
        return 0;
      } else if (a == "--arch")
        arch = value();
      else if (a == "--weights")
        weights = value();
      else if (a == "--config")
        config = value();
      else if (a == "--device")
        device = value();
      else if (a == "--json")
        json_path = value();
      else if (a == "--warmup")
        warmup = to_int(a, value(), 0);
      else if (a == "--repeat")
        repeat = to_int(a, value(), 1);
      else if (a == "--iters")
        iters = to_int(a, value(), 0);
      else if (a == "--size") {
        const std::string v = value();
        const auto x = v.find('x');
        if (x == std::string::npos) throw Error("--size expects HxW, e.g. 544x960");
        H = to_int("--size", v.substr(0, x), 1);
        W = to_int("--size", v.substr(x + 1), 1);
      } else {
        throw Error("unknown option '" + a + "' (see waft-bench --help)");
      }
    }
    if (arch.empty() == weights.empty()) throw Error("give exactly one of --arch and --weights");
    if (H == 0) throw Error("--size HxW is required");

    auto dev = Device::open(device);
    const DeviceInfo& di = dev->info();
    std::printf("device: %s | %s | driver %s\n", di.name.c_str(), di.platform_name.c_str(),
                di.driver_version.c_str());
    auto t = std::chrono::steady_clock::now();
    std::shared_ptr<WaftModel> model;
    Overrides ov;
    if (iters >= 0) ov.iters = iters;
    if (!arch.empty()) {
      const ArchSpec spec = official_arch(arch);
      TensorMap w = random_weights(spec, 1);
      ModelConfig cfg = resolve_config(w, nullptr, ov, arch_metadata(spec), 0);
      model = std::make_shared<WaftModel>(dev, std::move(w), std::move(cfg));
    } else {
      LoadOptions lo;
      lo.config_path = config;
      lo.overrides = ov;
      model = WaftModel::load(dev, weights, lo);
    }
    const ModelConfig& c = model->config();
    const double load_ms = ms_since(t);
    std::printf("model: %s (%zu parameters, T = %d), weights ready in %.0f ms\n",
                c.name.empty() ? "custom" : c.name.c_str(), c.parameters, c.iters, load_ms);

    // Graph build, with the program build cost apart: the first graph compiles (or loads from
    // the disk cache); a second graph of the same size finds every program in memory.
    const ProgramCacheStats before = dev->programs().stats();
    const double prog_s0 = dev->programs().build_seconds();
    t = std::chrono::steady_clock::now();
    auto graph = std::make_unique<WaftGraph>(*model, H, W);
    const double first_build_ms = ms_since(t);
    const double program_ms = (dev->programs().build_seconds() - prog_s0) * 1e3;
    const ProgramCacheStats after = dev->programs().stats();
    t = std::chrono::steady_clock::now();
    graph = std::make_unique<WaftGraph>(*model, H, W);
    const double cached_build_ms = ms_since(t);
    const MemoryPlan& plan = graph->graph().memory_plan();
    const size_t launches = graph->graph().nodes().size();
    std::printf("size: %dx%d (H x W); %zu kernel launches per inference\n", H, W, launches);
    std::printf(
        "graph build: %.0f ms first (of which programs %.0f ms: %d compiled, %d from disk "
        "cache), %.0f ms with programs cached\n",
        first_build_ms, program_ms, after.builds - before.builds,
        after.disk_hits - before.disk_hits, cached_build_ms);
    std::printf(
        "device memory: %.1f MiB activations planned (%.1f MiB if every tensor had its own), "
        "%.1f MiB weights\n",
        plan.peak_bytes / 1048576.0, plan.sum_bytes / 1048576.0, plan.external_bytes / 1048576.0);

    std::vector<float> left(size_t(H) * W * 3), right(left.size());
    for (size_t i = 0; i < left.size(); ++i) {
      left[i] = float((i * 37) % 256);
      right[i] = float((i * 37 + 11) % 256);
    }
    // First launches on PoCL compile the work-group functions: keep them out of the timing.
    for (int r = 0; r < warmup; ++r) graph->run(left, right);
    std::vector<double> totals;
    std::map<std::string, std::vector<double>> stage_ms;
    std::vector<std::string> stage_order;
    std::map<std::string, std::vector<double>> fam_ms;
    std::map<std::string, double> fam_flops;
    for (int r = 0; r < repeat; ++r) {
      t = std::chrono::steady_clock::now();
      graph->run(left, right);
      totals.push_back(ms_since(t));
      for (const auto& [s, ms] : graph->stage_timings()) {
        if (!stage_ms.count(s)) stage_order.push_back(s);
        stage_ms[s].push_back(ms);
      }
      for (const auto& f : graph->graph().family_timings()) {
        fam_ms[f.family].push_back(f.ms);
        fam_flops[f.family] = f.flops;
      }
      std::printf("run %d: %.1f ms\n", r + 1, totals.back());
    }
    const double tmed = median(totals);
    std::printf("\nend to end: median %.1f ms (min %.1f, max %.1f) over %d runs\n", tmed,
                *std::min_element(totals.begin(), totals.end()),
                *std::max_element(totals.begin(), totals.end()), repeat);
    nlohmann::json j;
    j["device"] = di.name;
    j["platform"] = di.platform_name;
    j["driver"] = di.driver_version;
    j["model"] = c.name.empty() ? "custom" : c.name;
    j["size"] = {H, W};
    j["iters"] = c.iters;
    j["total_ms"] = {{"median", tmed},
                     {"min", *std::min_element(totals.begin(), totals.end())},
                     {"max", *std::max_element(totals.begin(), totals.end())},
                     {"runs", repeat}};
    j["stages"] = nlohmann::json::array();
    j["iterations"] = nlohmann::json::array();
    std::printf("\nstage (device time, median)\n");
    for (const std::string& s : stage_order) {
      const double ms = median(stage_ms[s]);
      std::printf("  %-16s %9.1f ms\n", s.c_str(), ms);
      j["stages"].push_back({{"name", s}, {"ms", ms}});
      if (s.rfind("iteration ", 0) == 0)
        j["iterations"].push_back({{"index", std::stoi(s.substr(10))}, {"ms", ms}});
    }
    std::vector<std::pair<double, std::string>> fams;
    double device_total = 0;
    for (const auto& [f, v] : fam_ms) {
      fams.emplace_back(median(v), f);
      device_total += median(v);
    }
    std::sort(fams.rbegin(), fams.rend());
    j["kernels"] = nlohmann::json::array();
    std::printf("\nkernel family    time (ms)  share   GFLOP/s\n");
    for (const auto& [ms, f] : fams) {
      const double gflops = ms > 0 ? fam_flops[f] / (ms * 1e6) : 0;
      std::printf("  %-14s %9.1f %6.1f%% %9.1f\n", f.c_str(), ms, 100 * ms / device_total, gflops);
      j["kernels"].push_back(
          {{"family", f}, {"ms", ms}, {"gflops", gflops}, {"share", ms / device_total}});
    }
    std::printf("  %-14s %9.1f\n", "device total", device_total);
    j["device_ms"] = device_total;
    int fused = 0;
    double fused_bytes = 0;
    for (const auto& n : graph->graph().nodes()) {
      fused += n.fused_ops;
      fused_bytes += n.fused_bytes;
    }
    std::printf(
        "\nfusion: %d element-wise steps done in producers' epilogues, saving %d launches "
        "and %.0f MiB of memory traffic per inference\n",
        fused, fused, fused_bytes / 1048576.0);
    j["fused_ops"] = fused;
    j["fused_bytes"] = fused_bytes;
    j["launches"] = launches;
    j["peak_device_bytes"] = plan.peak_bytes;
    j["sum_tensor_bytes"] = plan.sum_bytes;
    j["weight_bytes"] = plan.external_bytes;
    j["graph_build_ms"] = {{"first", first_build_ms}, {"cached_programs", cached_build_ms}};
    j["program_build_ms"] = program_ms;
    j["programs_compiled"] = after.builds - before.builds;
    j["programs_from_disk"] = after.disk_hits - before.disk_hits;
    j["weights_ready_ms"] = load_ms;
    if (!json_path.empty()) {
      const std::string tmp = json_path + ".tmp";
      {
        std::ofstream out(tmp);
        if (!out) throw Error(json_path + ": cannot write");
        out << j.dump(1) << "\n";
      }
      std::rename(tmp.c_str(), json_path.c_str());
      std::printf("wrote %s\n", json_path.c_str());
    }
  } catch (const std::exception& e) {
    std::cerr << "waft-bench: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
