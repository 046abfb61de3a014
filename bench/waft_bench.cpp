// waft-bench: latency of WAFT-Stereo inference on one OpenCL device, end to end, per stage
// (encoder, classification, each regression iteration, output) and per kernel family, with the
// memory plan and the build costs reported apart from inference. --arch builds an official
// architecture with seeded random weights in memory (latency does not depend on the values).
// Each family's speed is set against the device's measured ceilings (host/peak.hpp): GFLOP/s
// and % of the FMA peak for the compute-bound families, GB/s and % of the copy bandwidth for
// the memory-bound ones. --plot draws the breakdown (and --iters-sweep) with OpenCV.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "bench/plot.hpp"
#include "host/atomic_file.hpp"
#include "host/device.hpp"
#include "host/peak.hpp"
#include "host/tuning_db.hpp"
#include "model/arch.hpp"
#include "model/waft.hpp"

using namespace waft;

namespace {

const char* kUsage = R"(waft-bench: WAFT-Stereo latency on an OpenCL device

Usage:
  waft-bench (--arch dav2s-4|dav2b-4|dav2l-5 | --weights MODEL [--config CFG]) --size HxW
             [--iters T] [--warmup N] [--repeat N] [--device SPEC] [--precision f32|f16]
             [--json FILE]
             [--plot FILE.png] [--iters-sweep 1,2,4,8] [--remeasure-peak] [--top N]

  --arch NAME     an official architecture with seeded random weights (no download)
  --weights FILE  a checkpoint (.pth or .safetensors), with --config its YAML
  --size HxW      input size, e.g. 544x960
  --iters T       regression iterations (default: the architecture's)
  --warmup N      untimed runs first (default 1)
  --repeat N      timed runs; medians are reported (default 3)
  --device SPEC   device index or name substring (default: WAFT_DEVICE, first GPU, first CPU)
  --precision P   storage of weights and activations: f32 (default) or f16 (half storage,
                  float arithmetic)
  --json FILE     also write the results as JSON (keys: device, size, iters, precision, total_ms
                  {median,min,max}, stages [{name,ms}], iterations [{index,ms}], kernels
                  [{family,ms,gflops,gbps,bound,pct_peak}], peak_gflops, peak_gbps,
                  gflops, pct_peak, peak_suspect, tuning, iters_sweep [{iters,median_ms}],
                  peak_device_bytes, ...)
  --plot FILE     draw the per-stage and per-family breakdown (and the sweep) as a PNG
  --iters-sweep L also time the whole inference at each iteration count of the list L
                  (e.g. 1,2,4,8: latency against iterations, in the table, JSON and plot)
  --top N         also list the N costliest kernel variants: launches of one kernel with the
                  same build options and global size, summed (median over the runs), with
                  their GFLOP/s and one node's name (JSON key top)
  --remeasure-peak  measure the device's FMA peak and copy bandwidth again (they are cached
                  per device in WAFT_CACHE_DIR, each the highest measured there: load only
                  lowers a ceiling; waft-bench-ops peak measures them too)

Memory-bound families (normalisation, element-wise, layout, resampling) are reported against
the copy bandwidth, with the bytes their tensor arguments hold (inputs + outputs); the others
against the FMA peak.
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

std::vector<int> int_list(const std::string& flag, const std::string& s) {
  std::vector<int> out;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ',')) out.push_back(to_int(flag, item, 1));
  if (out.empty()) throw Error(flag + " expects a comma-separated list, e.g. 1,2,4,8");
  return out;
}

// Families whose cost is moving bytes, not arithmetic: set against the copy bandwidth. A family
// not named here (a new one) is classed by its arithmetic intensity against the ridge point of
// the device's roofline.
bool memory_bound(const std::string& family, double flops, double bytes, const PeakFigures& p) {
  static const std::set<std::string> memory = {
      "instancenorm", "layernorm", "eltwise", "channels", "softmax",        "resize",
      "image",        "layout",    "warp",    "tiling",   "convex_upsample"};
  static const std::set<std::string> compute = {"gemm",           "conv2d",   "attention",
                                                "conv_transpose", "winograd", "upconv"};
  if (memory.count(family)) return true;
  if (compute.count(family)) return false;
  return bytes > 0 && p.gbps > 0 && flops / bytes < p.gflops / p.gbps;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    std::string arch, weights, config, device, json_path, plot_path;
    int H = 0, W = 0, warmup = 1, repeat = 3, iters = -1, top = 0;
    std::vector<int> sweep;
    bool remeasure_peak = false;
    DType storage = DType::F32;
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
      else if (a == "--precision") {
        const std::string v = value();
        if (v == "f32")
          storage = DType::F32;
        else if (v == "f16")
          storage = DType::F16;
        else
          throw Error("--precision " + v + ": expected f32 or f16");
      } else if (a == "--json")
        json_path = value();
      else if (a == "--plot")
        plot_path = value();
      else if (a == "--iters-sweep")
        sweep = int_list(a, value());
      else if (a == "--remeasure-peak")
        remeasure_peak = true;
      else if (a == "--top")
        top = to_int(a, value(), 1);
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
    const std::string worker_threads = pocl_worker_threads(di);
    if (!worker_threads.empty()) std::printf("PoCL worker threads: %s\n", worker_threads.c_str());
    if (!plot_path.empty() && !plot_can_write(plot_path))
      throw Error("--plot " + plot_path + ": expected a .png file name");
    // The ceilings the families are set against, from the cache after the first run.
    const PeakFigures peak = device_peak(*dev, remeasure_peak);
    // Each figure is the highest measured on this device (host/peak.hpp store_peak).
    const std::string when =
        peak.copy_measured_utc.empty()
            ? (peak.measured_utc.empty() ? "" : "measured " + peak.measured_utc + ", ")
            : "FMA measured " + peak.measured_utc + ", copy " + peak.copy_measured_utc + ", ";
    std::string peak_from = "measured now with kernels/peak.cl";
    if (peak.kept_stored_gflops || peak.kept_stored_gbps)
      peak_from += std::string("; the ") +
                   (peak.kept_stored_gflops && peak.kept_stored_gbps ? "FMA and copy figures"
                    : peak.kept_stored_gflops                        ? "FMA figure"
                                                                     : "copy figure") +
                   " stored before, higher, kept: " + when + "in " + peak.cache_file;
    if (peak.from_cache)
      peak_from = when + "the highest measured, cached in " + peak.cache_file +
                  "; --remeasure-peak to measure again";
    std::printf("device peak: FMA %.1f GFLOP/s, copy %.1f GB/s (%s)\n", peak.gflops, peak.gbps,
                peak_from.c_str());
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
    model->set_storage(storage);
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
    std::printf("size: %dx%d (H x W); %zu kernel launches per inference; %s storage\n", H, W,
                launches, dtype_name(storage));
    const std::string tuning = graph->graph().tuning().describe();
    std::printf("kernel choices in force: %s\n", tuning.c_str());
    // The measured choices the graph's launchers found (or tuned while it was built).
    const nlohmann::json tuned = dev->tuning_db().entries(&graph->graph().tuning());
    if (!tuned.empty()) std::printf("tuned (%s):\n", dev->tuning_db().path().c_str());
    for (auto it = tuned.begin(); it != tuned.end(); ++it)
      std::printf("  %s: %s\n", it.key().c_str(), describe_choice(it.value()).c_str());
    std::printf(
        "graph build: %.0f ms first (of which programs %.0f ms: %d compiled, %d from disk "
        "cache), %.0f ms with programs cached\n",
        first_build_ms, program_ms, after.builds - before.builds,
        after.disk_hits - before.disk_hits, cached_build_ms);
    std::printf(
        "device memory: %.1f MiB activations planned (%.1f MiB if every tensor had its own; %d "
        "outputs written over their residual), %.1f MiB weights\n",
        plan.peak_bytes / 1048576.0, plan.sum_bytes / 1048576.0, plan.residual_aliases,
        plan.external_bytes / 1048576.0);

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
    // --top: per kernel variant (kernel, build options and the arguments that choose a code path,
    // global size) its time in each run.
    const auto& graph_nodes = graph->graph().nodes();
    auto variant_key = [&](size_t i) {
      const NodeDesc& n = graph_nodes[i];
      std::string k = n.family + "/" + n.kernel + " [";
      for (size_t d = 0; d < n.global.size(); ++d)
        k += (d ? "x" : "") + std::to_string(n.global[d]);
      return k + "] " + n.options + (n.variant.empty() ? "" : " " + n.variant);
    };
    struct Variant {
      std::vector<double> ms;  // per run
      double flops = 0;        // per run
      int launches = 0;        // per run
      std::string example;     // one node's name
    };
    std::map<std::string, Variant> variants;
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
      if (top > 0) {
        for (const auto& n : graph->graph().node_timings()) {
          Variant& v = variants[variant_key(n.node)];
          if (v.ms.size() <= size_t(r)) v.ms.resize(r + 1, 0.0);
          v.ms[r] += n.ms;
          if (r == 0) {
            v.flops += n.flops;
            ++v.launches;
            if (v.example.empty()) v.example = n.name;
          }
        }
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
    if (!worker_threads.empty()) j["pocl_worker_threads"] = worker_threads;
    j["model"] = c.name.empty() ? "custom" : c.name;
    j["size"] = {H, W};
    j["iters"] = c.iters;
    j["precision"] = dtype_name(storage);
    j["total_ms"] = {{"median", tmed},
                     {"min", *std::min_element(totals.begin(), totals.end())},
                     {"max", *std::max_element(totals.begin(), totals.end())},
                     {"runs", repeat}};
    j["stages"] = nlohmann::json::array();
    j["iterations"] = nlohmann::json::array();
    std::printf("\nstage (device time, median)\n");
    std::vector<PlotBar> stage_bars;
    for (const std::string& s : stage_order) {
      const double ms = median(stage_ms[s]);
      std::printf("  %-16s %9.1f ms\n", s.c_str(), ms);
      stage_bars.push_back({s, ms, 0, false});
      j["stages"].push_back({{"name", s}, {"ms", ms}});
      if (s.rfind("iteration ", 0) == 0)
        j["iterations"].push_back({{"index", std::stoi(s.substr(10))}, {"ms", ms}});
    }
    std::vector<std::pair<double, std::string>> fams;
    double device_total = 0, total_flops = 0;
    for (const auto& [f, v] : fam_ms) {
      fams.emplace_back(median(v), f);
      device_total += median(v);
      total_flops += fam_flops[f];
    }
    std::sort(fams.rbegin(), fams.rend());
    // Bytes per family from the nodes' tensor arguments (the same every run).
    std::map<std::string, double> fam_bytes;
    const auto& nodes = graph->graph().nodes();
    for (size_t i = 0; i < nodes.size(); ++i)
      fam_bytes[nodes[i].family] += graph->graph().node_bytes(i);
    j["kernels"] = nlohmann::json::array();
    std::vector<PlotBar> fam_bars;
    std::printf(
        "\nkernel family    time (ms)  share   GFLOP/s      GB/s  of peak (C: FMA, M: copy "
        "bandwidth)\n");
    for (const auto& [ms, f] : fams) {
      const double gflops = ms > 0 ? fam_flops[f] / (ms * 1e6) : 0;
      const double gbps = ms > 0 ? fam_bytes[f] / (ms * 1e6) : 0;
      const bool mem = memory_bound(f, fam_flops[f], fam_bytes[f], peak);
      const double pct = mem ? (peak.gbps > 0 ? 100 * gbps / peak.gbps : 0)
                             : (peak.gflops > 0 ? 100 * gflops / peak.gflops : 0);
      std::printf("  %-14s %9.1f %6.1f%% %9.1f %9.1f %6.1f%% %c\n", f.c_str(), ms,
                  100 * ms / device_total, gflops, gbps, pct, mem ? 'M' : 'C');
      j["kernels"].push_back({{"family", f},
                              {"ms", ms},
                              {"gflops", gflops},
                              {"share", ms / device_total},
                              {"bytes", fam_bytes[f]},
                              {"gbps", gbps},
                              {"bound", mem ? "memory" : "compute"},
                              {"pct_peak", pct}});
      fam_bars.push_back({f, ms, pct, mem});
    }
    if (top > 0) {
      std::vector<std::pair<double, std::string>> order;
      for (const auto& [k, v] : variants) order.emplace_back(median(v.ms), k);
      std::sort(order.rbegin(), order.rend());
      if (order.size() > size_t(top)) order.resize(top);
      std::printf("\ncostliest kernel variants (median of the runs; launches per run)\n");
      j["top"] = nlohmann::json::array();
      for (const auto& [ms, k] : order) {
        const Variant& v = variants[k];
        const double gflops = ms > 0 ? v.flops / (ms * 1e6) : 0;
        std::printf("  %9.1f ms %5.1f%% %8.1f GFLOP/s %4dx  %s\n      e.g. %s\n", ms,
                    device_total > 0 ? 100 * ms / device_total : 0.0, gflops, v.launches, k.c_str(),
                    v.example.c_str());
        j["top"].push_back({{"variant", k},
                            {"ms", ms},
                            {"gflops", gflops},
                            {"launches", v.launches},
                            {"example", v.example}});
      }
    }
    // No kernel that does its FLOPs can beat the FMA peak: a family above it means the cached
    // peak was measured while other work ran (seen: 142 GFLOP/s stored for a 412 GFLOP/s
    // device). Winograd's FLOPs are counted as the direct convolution's and upconv's as the two
    // convolutions it replaces, so those two may.
    std::string peak_suspect;
    for (const auto& [ms, f] : fams) {
      if (f == "winograd" || f == "upconv" || ms <= 0 || peak.gflops <= 0) continue;
      if (!memory_bound(f, fam_flops[f], fam_bytes[f], peak) &&
          fam_flops[f] / (ms * 1e6) > 1.05 * peak.gflops)
        peak_suspect += (peak_suspect.empty() ? "" : ", ") + f;
    }
    if (!peak_suspect.empty())
      std::printf(
          "\nwarning: %s ran above the FMA peak of %.1f GFLOP/s %s%s: that peak is too low "
          "(measured while the machine was busy?); rerun with --remeasure-peak on an idle "
          "machine\n",
          peak_suspect.c_str(), peak.gflops,
          peak.from_cache || peak.kept_stored_gflops ? "cached at " : "measured at ",
          peak.measured_utc.c_str());
    j["peak_suspect"] = !peak_suspect.empty();
    const double inf_gflops = device_total > 0 ? total_flops / (device_total * 1e6) : 0;
    const double inf_pct = peak.gflops > 0 ? 100 * inf_gflops / peak.gflops : 0;
    const double e2e_gflops = tmed > 0 ? total_flops / (tmed * 1e6) : 0;
    std::printf("  %-14s %9.1f         %9.1f           %6.1f%% C\n", "device total", device_total,
                inf_gflops, inf_pct);
    std::printf(
        "\ninference: %.4g GFLOP, %.1f GFLOP/s over the device time = %.1f %% of the %.1f GFLOP/s "
        "peak; %.1f GFLOP/s over the end-to-end median (%.1f %%); the FLOP limit is %.0f ms\n",
        total_flops * 1e-9, inf_gflops, inf_pct, peak.gflops, e2e_gflops,
        peak.gflops > 0 ? 100 * e2e_gflops / peak.gflops : 0.0,
        peak.gflops > 0 ? total_flops / (peak.gflops * 1e6) : 0.0);
    j["device_ms"] = device_total;
    j["peak_gflops"] = peak.gflops;
    j["peak_gbps"] = peak.gbps;
    j["peak_from_cache"] = peak.from_cache;
    j["peak_measured_utc"] = peak.measured_utc;
    j["peak_copy_measured_utc"] =
        peak.copy_measured_utc.empty() ? peak.measured_utc : peak.copy_measured_utc;
    j["flops"] = total_flops;
    j["gflops"] = inf_gflops;
    j["pct_peak"] = inf_pct;
    j["gflops_end_to_end"] = e2e_gflops;
    j["tuning"] = tuning;
    j["tuned"] = nlohmann::json::object();
    for (auto it = tuned.begin(); it != tuned.end(); ++it)
      j["tuned"][it.key()] = describe_choice(it.value());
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
    j["residual_aliases"] = plan.residual_aliases;
    j["weight_bytes"] = plan.external_bytes;
    j["graph_build_ms"] = {{"first", first_build_ms}, {"cached_programs", cached_build_ms}};
    j["program_build_ms"] = program_ms;
    j["programs_compiled"] = after.builds - before.builds;
    j["programs_from_disk"] = after.disk_hits - before.disk_hits;
    j["weights_ready_ms"] = load_ms;

    // Latency against the number of regression iterations: one graph per count, built on the
    // same weights (the constant pool is shared), timed end to end like the main runs.
    std::vector<SweepPoint> sweep_points;
    if (!sweep.empty()) {
      graph.reset();  // its memory is not needed any more
      const int keep_iters = model->config().iters;
      std::printf("\nlatency against iterations (end to end, median of %d after %d warm-up)\n",
                  repeat, warmup);
      std::printf("  %4s %12s %10s %10s\n", "T", "median (ms)", "min", "max");
      j["iters_sweep"] = nlohmann::json::array();
      for (const int T : sweep) {
        model->mutable_config().iters = T;
        WaftGraph g(*model, H, W);
        for (int r = 0; r < warmup; ++r) g.run(left, right);
        std::vector<double> ts;
        for (int r = 0; r < repeat; ++r) {
          const auto t0 = std::chrono::steady_clock::now();
          g.run(left, right);
          ts.push_back(ms_since(t0));
        }
        const SweepPoint pt{T, median(ts), *std::min_element(ts.begin(), ts.end()),
                            *std::max_element(ts.begin(), ts.end())};
        std::printf("  %4d %12.1f %10.1f %10.1f\n", T, pt.median_ms, pt.min_ms, pt.max_ms);
        j["iters_sweep"].push_back({{"iters", T},
                                    {"median_ms", pt.median_ms},
                                    {"min_ms", pt.min_ms},
                                    {"max_ms", pt.max_ms}});
        sweep_points.push_back(pt);
      }
      model->mutable_config().iters = keep_iters;
      const LineFit fit = fit_line(sweep_points);
      if (sweep_points.size() >= 2) {
        std::printf("  fit: %.1f ms + %.1f ms per iteration (largest deviation %.1f %%)\n",
                    fit.intercept, fit.slope, 100 * fit.max_rel_dev);
        j["iters_fit"] = {{"intercept_ms", fit.intercept},
                          {"ms_per_iteration", fit.slope},
                          {"max_rel_deviation", fit.max_rel_dev}};
      }
    }

    if (!plot_path.empty()) {
      PlotData pd;
      char title[256];
      char lat[32];
      if (tmed >= 1000)
        std::snprintf(lat, sizeof lat, "%.2f s", tmed / 1e3);
      else
        std::snprintf(lat, sizeof lat, "%.0f ms", tmed);
      std::snprintf(title, sizeof title, "%s %dx%d, T = %d: %s end to end (median of %d)",
                    c.name.empty() ? "custom" : c.name.c_str(), H, W, c.iters, lat, repeat);
      pd.title = title;
      char sub[256];
      std::snprintf(sub, sizeof sub,
                    "%s | peak %.0f GFLOP/s FMA, %.1f GB/s copy | inference %.0f GFLOP/s = %.0f%% "
                    "of peak",
                    di.name.c_str(), peak.gflops, peak.gbps, inf_gflops, inf_pct);
      pd.subtitle = sub;
      pd.stages = stage_bars;
      pd.families = fam_bars;
      pd.sweep = sweep_points;
      write_plot(plot_path, pd);
      std::printf("wrote %s\n", plot_path.c_str());
    }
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
