// waft-stereo: the command-line program. Subcommands grow with the engine; each one validates
// its flags and names the one at fault.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <map>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "host/device.hpp"
#include "host/graph.hpp"
#include "host/image_io.hpp"
#include "host/npy.hpp"
#include "host/ops/eltwise.hpp"
#include "host/ops/gemm.hpp"
#include "host/tuning.hpp"
#include "host/weights.hpp"
#include "model/config.hpp"
#include "model/inference.hpp"
#include "model/waft.hpp"

using namespace waft;

namespace {

const char* kUsage = R"(waft-stereo: WAFT-Stereo stereo matching on any OpenCL device

Usage:
  waft-stereo run --weights MODEL --left L.png --right R.png --out DISP [options]
        estimate the disparity of a rectified pair. DISP by extension: .pfm (float32,
        Middlebury), .npy (float32 H x W), .png (16-bit, disparity x 256, KITTI). MODEL is an
        official .pth (peft LoRA keys unmerged) or a converted .safetensors
  waft-stereo info MODEL [--config CFG.yaml]
        print the resolved architecture, parameter count and iterations
  waft-stereo convert MODEL.pth [--config CFG.yaml] -o MODEL.safetensors [--half]
        merge LoRA and write float32 (or float16) weights with the resolved configuration in
        the metadata, so that run needs no YAML
  waft-stereo video --weights MODEL --left-seq L --right-seq R --out-dir DIR [options]
        one disparity per frame of two image sequences (printf patterns such as
        left/%06d.png) or two video files, written as DIR/disp_<frame>.<format>
  waft-stereo devices
        list every OpenCL device with its capabilities
  waft-stereo demo [--tokens N] [--width C] [--repeat N]
        build and run a small transformer-MLP graph; print the memory plan and timings
  waft-stereo --help | --version

Options of run, info and convert:
  --config CFG.yaml   the official YAML (MAX_DISP, LOSS, TASK, LoRA alpha); without it a
                      converted file's metadata is used, else the official values, with a notice
  --iters T           regression iterations (default: len(TASK) of the config)
  --max-disp D        MAX_DISP (default: the config's)
  --lora-alpha A      LoRA alpha for the merge (default: the config's, else 16)
  --vis VIS.png       run: also write the disparity in the turbo colour map (range printed)
  --uncertainty U.png run: also write a heat map of the uncertainty (0..1)
  --save-iters DIR    run: also write each iteration's disparity as DIR/iter<i>.pfm
  --repeat N          run: run N times and print the latency of each (default 1)
  --tile HxW          run: overlapping tiles of HxW (multiples of 16, step = tile - 16),
                      blended with the official Gaussian window; memory bounded by the tile
  --scale F           run: run at F times the size (0 < F <= 1), outputs resized back
  --hierarchical F1,F2,...  run: coarse to fine scales, each starting from the previous result
                      (official heirarchical_inference); combinable with --tile
  --budget-ms B       run: stop iterating once the next iteration would exceed B ms (measured
                      per-iteration latency); the output says how many iterations ran
  --max-mem MiB       run: device memory to plan for (default: the device's); an input that
                      does not fit is tiled automatically, with a notice
  --half              convert: store float16
  --device SPEC       device index (as listed by 'devices') or a case-insensitive substring of
                      "platform / device name"; default: WAFT_DEVICE, else the first GPU, else
                      the first CPU device (PoCL)
  --quiet             run: no progress lines

Options of video:
  --warm-start        start each frame from the previous frame's disparity (no classification
                      step after the first frame); per-frame latency of both modes is printed
  --format F          pfm (default), npy or png (16-bit, disparity x 256)
  --max-frames N      stop after N frames

Environment:
  WAFT_DEVICE       default device spec
  WAFT_CACHE_DIR    compiled-program cache folder ("off" disables; default ~/.cache/waft-stereo)
  WAFT_KERNELS_DIR  load kernels/<family>.cl from this folder instead of the embedded copies
  WAFT_GEMM, WAFT_CONV, WAFT_ATTENTION   force kernel style: cpu | tiled
  WAFT_VERBOSE=1    log program builds and cache hits
)";

int parse_positive(const std::string& flag, const char* v) {
  char* end = nullptr;
  const long x = std::strtol(v, &end, 10);
  if (!*v || *end || x <= 0 || x > 1 << 24)
    throw Error(flag + " expects a positive integer, got '" + std::string(v) + "'");
  return static_cast<int>(x);
}

int cmd_devices() {
  const auto all = list_devices();
  if (all.empty()) {
    std::cerr << "waft-stereo: no OpenCL device found (install an ICD, e.g. pocl-opencl-icd)\n";
    return 1;
  }
  for (const auto& d : all) {
    std::printf("%d: %s\n", d.index, d.name.c_str());
    std::printf("   platform       %s (%s)\n", d.platform_name.c_str(), d.platform_version.c_str());
    std::printf("   type           %s\n", d.type_name().c_str());
    std::printf("   version        %s, driver %s\n", d.version.c_str(), d.driver_version.c_str());
    std::printf("   OpenCL C       %s\n", d.opencl_c_version.c_str());
    std::printf("   compute units  %u\n", d.compute_units);
    std::printf("   global memory  %.2f GiB (max buffer %.2f GiB)\n",
                d.global_mem_bytes / 1073741824.0, d.max_alloc_bytes / 1073741824.0);
    std::printf("   local memory   %.0f KiB (%s)\n", d.local_mem_bytes / 1024.0,
                d.local_mem_is_dedicated ? "dedicated" : "global memory");
    std::printf("   work-group     %zu\n", d.max_work_group_size);
    std::printf("   fp16           %s\n", d.fp16 ? "yes (cl_khr_fp16)" : "no");
    std::printf("   subgroups      %s\n", d.subgroups ? "yes" : "no");
    std::printf("   kernel styles  %s\n", Tuning::for_device(d).describe().c_str());
  }
  return 0;
}

int cmd_demo(const std::string& device_spec, int tokens, int width, int repeat) {
  auto dev = Device::open(device_spec);
  std::printf("device: %s (%s)\n", dev->info().name.c_str(), dev->info().platform_name.c_str());
  Graph g(dev);
  std::printf("kernel styles: %s\n", g.tuning().describe().c_str());
  // x + fc2(GELU(fc1(x))): the MLP half of a ViT block with its residual fused.
  const TensorId x = g.input("x", Shape{1, 1, tokens, width});
  const auto fc1 =
      ops::upload_linear(g, "fc1", std::vector<float>(size_t(4) * width * width, 0.01f),
                         std::vector<float>(4 * width, 0.f), 4 * width, width);
  const auto fc2 =
      ops::upload_linear(g, "fc2", std::vector<float>(size_t(4) * width * width, 0.01f),
                         std::vector<float>(width, 0.f), width, 4 * width);
  const TensorId h = ops::linear(g, "mlp.fc1", x, fc1, {ops::Act::Gelu});
  ops::GemmEpilogue res;
  res.residual = x;
  const TensorId y = ops::linear(g, "mlp.fc2", h, fc2, res);
  g.mark_output(y);
  g.compile();
  std::printf("graph: %zu nodes, compiled in %.1f ms (programs: %d built, %d from disk)\n",
              g.nodes().size(), g.compile_seconds() * 1e3, dev->programs().stats().builds,
              dev->programs().stats().disk_hits);
  std::printf("memory: peak %.2f MiB planned, %.2f MiB if every tensor had its own buffer\n",
              g.memory_plan().peak_bytes / 1048576.0, g.memory_plan().sum_bytes / 1048576.0);
  g.write(x, std::vector<float>(size_t(tokens) * width, 1.f));
  g.run();  // warm-up (first launches compile work-group functions on PoCL)
  for (int r = 0; r < repeat; ++r) {
    g.run();
    double total = 0;
    for (const auto& f : g.family_timings()) total += f.ms;
    std::printf("run %d: %.3f ms on device\n", r + 1, total);
  }
  for (const auto& n : g.node_timings())
    std::printf("  %-10s %-8s %9.3f ms %8.1f GFLOP/s\n", n.name.c_str(), n.family.c_str(), n.ms,
                n.ms > 0 ? n.flops / (n.ms * 1e6) : 0.0);
  const auto out = g.read(y);
  // Every input is 1 and every weight 0.01: y = 1 + 0.01 * 4C * GELU(0.01 * C).
  const double hval = 0.01 * width;
  const double gelu = 0.5 * hval * (1 + std::erf(hval / std::sqrt(2.0)));
  const double expect = 1 + 0.01 * 4 * width * gelu;
  std::printf("check: y[0] = %.6f, expected %.6f\n", out[0], expect);
  return std::fabs(out[0] - expect) <= 1e-3 * std::fabs(expect) ? 0 : 1;
}

struct Flags {
  std::string cmd, positional, device, left, right, weights, config, out, vis, uncertainty,
      save_iters;
  int tokens = 2040, width = 384, repeat = 0;
  int tile_h = 0, tile_w = 0;
  double scale = 0;               // 0: not given
  std::vector<double> hierarchy;  // --hierarchical
  double max_mem_mib = 0;         // 0: the device's memory
  double budget_ms = 0;           // --budget-ms
  std::string left_seq, right_seq, out_dir, format = "pfm";
  bool warm_start = false;
  int max_frames = 0;
  bool half = false, quiet = false;
  Overrides overrides;
};

double parse_double(const std::string& flag, const char* v) {
  char* end = nullptr;
  const double x = std::strtod(v, &end);
  if (!*v || *end || !std::isfinite(x))
    throw Error(flag + " expects a number, got '" + std::string(v) + "'");
  return x;
}

Flags parse(const std::vector<std::string>& args) {
  Flags f;
  f.cmd = args[0];
  // Which flags each command accepts: anything else is an error that names it.
  const std::map<std::string, std::vector<std::string>> accepted = {
      {"run",
       {"--left",       "--right",     "--weights", "-o",         "--out",        "--output",
        "--vis",        "--config",    "--iters",   "--max-disp", "--lora-alpha", "--uncertainty",
        "--save-iters", "--repeat",    "--device",  "--tile",     "--scale",      "--hierarchical",
        "--max-mem",    "--budget-ms", "--quiet"}},
      {"info", {"--config", "--iters", "--max-disp", "--lora-alpha"}},
      {"convert",
       {"--config", "-o", "--out", "--output", "--half", "--iters", "--max-disp", "--lora-alpha"}},
      {"video",
       {"--weights", "--config", "--left-seq", "--right-seq", "--out-dir", "--format",
        "--warm-start", "--iters", "--max-disp", "--lora-alpha", "--device", "--max-frames",
        "--quiet"}},
      {"devices", {}},
      {"demo", {"--device", "--tokens", "--width", "--repeat"}}};
  auto acc = accepted.find(f.cmd);
  if (acc == accepted.end())
    throw Error("unknown command '" + f.cmd + "' (see waft-stereo --help)");
  for (size_t i = 1; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (a.empty() || a[0] != '-') {
      if (!f.positional.empty() || (f.cmd != "info" && f.cmd != "convert"))
        throw Error("unexpected argument '" + a + "' for '" + f.cmd + "'");
      f.positional = a;
      continue;
    }
    if (std::find(acc->second.begin(), acc->second.end(), a) == acc->second.end())
      throw Error("unknown option '" + a + "' for '" + f.cmd + "' (see waft-stereo --help)");
    auto value = [&]() -> const char* {
      if (i + 1 >= args.size()) throw Error(a + " needs a value");
      return args[++i].c_str();
    };
    if (a == "--device")
      f.device = value();
    else if (a == "--left")
      f.left = value();
    else if (a == "--right")
      f.right = value();
    else if (a == "--weights")
      f.weights = value();
    else if (a == "--config")
      f.config = value();
    else if (a == "-o" || a == "--out" || a == "--output")
      f.out = value();
    else if (a == "--vis")
      f.vis = value();
    else if (a == "--tile") {
      const std::string v = value();
      const auto x = v.find('x');
      char *e1 = nullptr, *e2 = nullptr;
      const long th = x == std::string::npos ? 0 : std::strtol(v.substr(0, x).c_str(), &e1, 10);
      const long tw = x == std::string::npos ? 0 : std::strtol(v.substr(x + 1).c_str(), &e2, 10);
      if (x == std::string::npos || *e1 || *e2 || th <= 16 || tw <= 16 || th % 16 || tw % 16 ||
          th > 16384 || tw > 16384)
        throw Error(
            "--tile expects HxW, positive multiples of 16 larger than 16 (e.g. 512x768), got '" +
            v + "'");
      f.tile_h = int(th);
      f.tile_w = int(tw);
    } else if (a == "--scale") {
      f.scale = parse_double(a, value());
      if (!(f.scale > 0 && f.scale <= 1)) throw Error("--scale must be in (0, 1]");
    } else if (a == "--hierarchical") {
      std::string v = value(), item;
      std::stringstream ss(v);
      while (std::getline(ss, item, ',')) {
        const double x = parse_double(a, item.c_str());
        if (!(x > 0 && x <= 1))
          throw Error("--hierarchical factors must be in (0, 1], got " + item);
        if (!f.hierarchy.empty() && !(x > f.hierarchy.back()))
          throw Error("--hierarchical factors must increase (coarse to fine), got '" + v + "'");
        f.hierarchy.push_back(x);
      }
      if (f.hierarchy.empty()) throw Error("--hierarchical needs factors, e.g. 0.5,1");
    } else if (a == "--budget-ms") {
      f.budget_ms = parse_double(a, value());
      if (!(f.budget_ms > 0)) throw Error("--budget-ms must be positive");
    } else if (a == "--left-seq") {
      f.left_seq = value();
    } else if (a == "--right-seq") {
      f.right_seq = value();
    } else if (a == "--out-dir") {
      f.out_dir = value();
    } else if (a == "--format") {
      f.format = value();
      if (f.format != "pfm" && f.format != "npy" && f.format != "png")
        throw Error("--format expects pfm, npy or png, got '" + f.format + "'");
    } else if (a == "--warm-start") {
      f.warm_start = true;
    } else if (a == "--max-frames") {
      f.max_frames = parse_positive(a, value());
    } else if (a == "--max-mem") {
      f.max_mem_mib = parse_double(a, value());
      if (!(f.max_mem_mib > 0)) throw Error("--max-mem must be positive (MiB)");
    } else if (a == "--uncertainty")
      f.uncertainty = value();
    else if (a == "--save-iters")
      f.save_iters = value();
    else if (a == "--half")
      f.half = true;
    else if (a == "--quiet")
      f.quiet = true;
    else if (a == "--tokens")
      f.tokens = parse_positive(a, value());
    else if (a == "--width")
      f.width = parse_positive(a, value());
    else if (a == "--repeat")
      f.repeat = parse_positive(a, value());
    else if (a == "--iters") {
      const char* v = value();
      char* end = nullptr;
      const long x = std::strtol(v, &end, 10);
      if (!*v || *end || x < 0 || x > 64)
        throw Error("--iters expects an integer from 0 to 64, got '" + std::string(v) + "'");
      f.overrides.iters = static_cast<int>(x);
    } else if (a == "--max-disp") {
      const double x = parse_double(a, value());
      if (!(x > 0)) throw Error("--max-disp must be positive");
      f.overrides.max_disp = x;
    } else if (a == "--lora-alpha") {
      f.overrides.lora_alpha = parse_double(a, value());
    }
  }
  return f;
}

void need(const std::string& v, const char* flag, const std::string& cmd) {
  if (v.empty()) throw Error(cmd + " needs " + flag + " (see waft-stereo --help)");
}

LoadOptions load_options(const Flags& f) {
  LoadOptions lo;
  lo.config_path = f.config;
  lo.overrides = f.overrides;
  return lo;
}

void print_config_messages(const ModelConfig& c) {
  for (const auto& n : c.notices) std::fprintf(stderr, "notice: %s\n", n.c_str());
  for (const auto& w : c.warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
}

int cmd_info(const Flags& f) {
  need(f.positional, "MODEL", "info");
  // Shapes and config only: no device needed.
  LoadedWeights w = load_weights(f.positional);
  std::optional<YamlConfig> yaml;
  if (!f.config.empty()) yaml = read_yaml_config(f.config);
  const double alpha = resolve_lora_alpha(yaml ? &*yaml : nullptr, f.overrides, w.metadata);
  const LoraMergeReport rep = merge_lora(w.tensors, alpha);
  const ModelConfig c =
      resolve_config(w.tensors, yaml ? &*yaml : nullptr, f.overrides, w.metadata, rep.rank);
  print_config_messages(c);
  std::printf("file:         %s (%s, %zu tensors)\n", f.positional.c_str(), w.format.c_str(),
              w.tensors.size());
  std::fputs(c.describe().c_str(), stdout);
  return 0;
}

int cmd_convert(const Flags& f) {
  need(f.positional, "MODEL.pth", "convert");
  need(f.out, "-o MODEL.safetensors", "convert");
  std::fprintf(stderr, "reading %s\n", f.positional.c_str());
  LoadedWeights w = load_weights(f.positional);
  std::optional<YamlConfig> yaml;
  if (!f.config.empty()) yaml = read_yaml_config(f.config);
  const double alpha = resolve_lora_alpha(yaml ? &*yaml : nullptr, f.overrides, w.metadata);
  const LoraMergeReport rep = merge_lora(w.tensors, alpha);
  const ModelConfig c =
      resolve_config(w.tensors, yaml ? &*yaml : nullptr, f.overrides, w.metadata, rep.rank);
  print_config_messages(c);
  std::fprintf(stderr, "merged LoRA into %d modules (rank %d, alpha %g); writing %s (%s)\n",
               rep.merged, rep.rank, alpha, f.out.c_str(), f.half ? "float16" : "float32");
  save_safetensors(f.out, w.tensors, c.to_metadata(), f.half);
  return 0;
}

std::string lower_extension(const std::string& path) {
  std::string e = std::filesystem::path(path).extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return std::tolower(c); });
  return e;
}

// Refuses an output name before any work is done, so a run never ends in a failed write.
void check_output(const std::string& path, const std::vector<std::string>& exts, const char* flag) {
  if (path.empty()) return;
  const std::string e = lower_extension(path);
  if (std::find(exts.begin(), exts.end(), e) == exts.end()) {
    std::string list;
    for (const auto& x : exts) list += (list.empty() ? "" : ", ") + x;
    throw Error(std::string(flag) + " " + path + ": unsupported extension (use " + list + ")");
  }
  const auto dir = std::filesystem::path(path).parent_path();
  if (!dir.empty() && !std::filesystem::is_directory(dir))
    throw Error(std::string(flag) + " " + path + ": folder " + dir.string() + " does not exist");
}

int cmd_run(const Flags& f) {
  need(f.left, "--left", "run");
  need(f.right, "--right", "run");
  need(f.weights, "--weights", "run");
  need(f.out, "--out DISP", "run");
  check_output(f.out, {".pfm", ".npy", ".png"}, "--out");
  check_output(f.vis, {".png", ".jpg", ".jpeg", ".bmp"}, "--vis");
  check_output(f.uncertainty, {".png", ".jpg", ".jpeg", ".bmp"}, "--uncertainty");
  auto say = [&](const std::string& s) {
    if (!f.quiet) std::fprintf(stderr, "%s\n", s.c_str());
  };
  auto ms_since = [](std::chrono::steady_clock::time_point t) {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count();
  };
  char buf[256];
  const RgbImage left = load_rgb(f.left), right = load_rgb(f.right);
  for (const auto* img : {&left, &right})
    for (const auto& n : img->notices) std::fprintf(stderr, "notice: %s\n", n.c_str());
  if (left.height != right.height || left.width != right.width)
    throw Error("the images differ in size: " + f.left + " is " + std::to_string(left.width) + "x" +
                std::to_string(left.height) + ", " + f.right + " is " +
                std::to_string(right.width) + "x" + std::to_string(right.height));
  auto dev = Device::open(f.device);
  say("device: " + dev->info().name + " (" + dev->info().platform_name + ")");
  say("input: " + std::to_string(left.width) + "x" + std::to_string(left.height));
  auto t = std::chrono::steady_clock::now();
  auto model = WaftModel::load(dev, f.weights, load_options(f));
  print_config_messages(model->config());
  std::snprintf(buf, sizeof buf, "loaded %s (%s, %zu parameters, T = %d) in %.0f ms",
                f.weights.c_str(),
                model->config().name.empty() ? "custom" : model->config().name.c_str(),
                model->config().parameters, model->config().iters, ms_since(t));
  say(buf);
  // Tiles, scales, hierarchy: explicit, or a tile chosen when the input does not fit.
  InferenceOptions io;
  io.tile_h = f.tile_h;
  io.tile_w = f.tile_w;
  io.factors =
      !f.hierarchy.empty() ? f.hierarchy : std::vector<double>{f.scale > 0 ? f.scale : 1.0};
  const size_t budget = f.max_mem_mib > 0 ? size_t(f.max_mem_mib * 1048576.0)
                                          : size_t(dev->info().global_mem_bytes * 0.9);
  if (io.tile_h == 0) {
    const auto [th, tw] = fit_tile(*model, left.height, left.width, io.factors.back(), budget);
    if (th) {
      std::snprintf(buf, sizeof buf,
                    "notice: the whole input needs more than %.0f MiB of device memory: using "
                    "%dx%d tiles (--tile to choose)",
                    budget / 1048576.0, th, tw);
      std::fprintf(stderr, "%s\n", buf);
      io.tile_h = th;
      io.tile_w = tw;
    }
  }
  WaftOutputs out;
  const int runs = std::max(1, f.repeat);
  if (io.tile_h || io.factors.size() > 1 || io.factors[0] != 1.0) {
    if (f.budget_ms > 0) throw Error("--budget-ms works on untiled, unscaled runs only");
    t = std::chrono::steady_clock::now();
    Inference inf(*model, left.height, left.width, io);
    std::string levels;
    for (size_t l = 0; l < inf.levels(); ++l) {
      std::snprintf(buf, sizeof buf, "%s%g (%d tile%s)", l ? ", " : "", io.factors[l],
                    inf.tiles_per_level(l), inf.tiles_per_level(l) == 1 ? "" : "s");
      levels += buf;
    }
    std::snprintf(buf, sizeof buf, "levels: %s; %.1f MiB of activations at once, built in %.0f ms",
                  levels.c_str(), inf.peak_device_bytes() / 1048576.0, ms_since(t));
    say(buf);
    for (int r = 0; r < runs; ++r) {
      t = std::chrono::steady_clock::now();
      out = inf.run(left.data, right.data);
      std::snprintf(buf, sizeof buf, "inference %d: %.1f ms", r + 1, ms_since(t));
      say(buf);
    }
  } else {
    t = std::chrono::steady_clock::now();
    WaftGraph graph(*model, left.height, left.width);
    std::snprintf(
        buf, sizeof buf,
        "graph: %zu kernels, %.1f MiB of activations (%.1f MiB without reuse), built in %.0f ms",
        graph.graph().nodes().size(), graph.graph().memory_plan().peak_bytes / 1048576.0,
        graph.graph().memory_plan().sum_bytes / 1048576.0, ms_since(t));
    say(buf);
    for (int r = 0; r < runs; ++r) {
      t = std::chrono::steady_clock::now();
      if (f.budget_ms > 0) {
        AnytimeOptions ao;
        ao.budget_ms = f.budget_ms;
        out = graph.run_anytime(left.data, right.data, nullptr, ao);
      } else {
        out = graph.run(left.data, right.data);
      }
      std::snprintf(buf, sizeof buf, "inference %d: %.1f ms, %d of %d iterations", r + 1,
                    ms_since(t), out.iterations, model->config().iters);
      std::string line = buf;
      for (const auto& [stage, ms] : graph.stage_timings()) {
        std::snprintf(buf, sizeof buf, " | %s %.1f", stage.c_str(), ms);
        line += buf;
      }
      say(line + " (device ms per stage)");
    }
  }
  write_disparity(f.out, out.height, out.width, out.disparity);
  say("wrote " + f.out);
  if (!f.vis.empty()) {
    const auto [lo, hi] = write_colormap(f.vis, out.height, out.width, out.disparity);
    std::snprintf(buf, sizeof buf, "wrote %s (turbo, disparity %.2f to %.2f px)", f.vis.c_str(), lo,
                  hi);
    say(buf);
  }
  if (!f.uncertainty.empty()) {
    if (out.uncertainty.empty())
      throw Error("--uncertainty needs at least one iteration (--iters >= 1)");
    write_colormap(f.uncertainty, out.height, out.width, out.uncertainty, 0.f, 1.f);
    say("wrote " + f.uncertainty + " (turbo, uncertainty 0 to 1)");
  }
  if (!f.save_iters.empty()) {
    std::filesystem::create_directories(f.save_iters);
    for (size_t i = 0; i < out.iter_disparity.size(); ++i) {
      const std::string p = f.save_iters + "/iter" + std::to_string(i) + ".pfm";
      write_disparity(p, out.height, out.width, out.iter_disparity[i]);
      say("wrote " + p);
    }
  }
  return 0;
}

int cmd_video(const Flags& f) {
  need(f.weights, "--weights", "video");
  need(f.left_seq, "--left-seq", "video");
  need(f.right_seq, "--right-seq", "video");
  need(f.out_dir, "--out-dir DIR", "video");
  auto say = [&](const std::string& s) {
    if (!f.quiet) std::fprintf(stderr, "%s\n", s.c_str());
  };
  cv::VideoCapture lcap(f.left_seq), rcap(f.right_seq);
  if (!lcap.isOpened()) throw Error(f.left_seq + ": cannot open as an image sequence or video");
  if (!rcap.isOpened()) throw Error(f.right_seq + ": cannot open as an image sequence or video");
  std::filesystem::create_directories(f.out_dir);
  auto dev = Device::open(f.device);
  say("device: " + dev->info().name + " (" + dev->info().platform_name + ")");
  auto model = WaftModel::load(dev, f.weights, load_options(f));
  print_config_messages(model->config());
  std::unique_ptr<WaftGraph> cold, warm;
  std::vector<float> prev;
  std::vector<double> cold_ms, warm_ms;
  char buf[256];
  auto to_rgb = [](const cv::Mat& bgr) {
    cv::Mat rgb, f32;
    cv::cvtColor(bgr, rgb, bgr.channels() == 1 ? cv::COLOR_GRAY2RGB : cv::COLOR_BGR2RGB);
    rgb.convertTo(f32, CV_32F, rgb.depth() == CV_16U ? 1.0 / 257.0 : 1.0);
    return std::vector<float>(f32.ptr<float>(), f32.ptr<float>() + f32.total() * 3);
  };
  int frame = 0;
  for (;; ++frame) {
    if (f.max_frames && frame >= f.max_frames) break;
    cv::Mat l, r;
    if (!lcap.read(l) || !rcap.read(r)) break;
    if (l.size() != r.size())
      throw Error("frame " + std::to_string(frame) + ": left and right differ in size");
    if (!cold) {
      cold = std::make_unique<WaftGraph>(*model, l.rows, l.cols);
      if (f.warm_start) {
        WaftGraphOptions wo;
        wo.disp_init = true;
        warm = std::make_unique<WaftGraph>(*model, l.rows, l.cols, wo);
      }
      say("size " + std::to_string(l.cols) + "x" + std::to_string(l.rows) + ", graphs built");
    } else if (l.rows != cold->height() || l.cols != cold->width()) {
      throw Error("frame " + std::to_string(frame) + " changes size");
    }
    const auto t = std::chrono::steady_clock::now();
    const bool use_warm = warm && !prev.empty();
    const WaftOutputs out =
        use_warm ? warm->run(to_rgb(l), to_rgb(r), &prev) : cold->run(to_rgb(l), to_rgb(r));
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count();
    (use_warm ? warm_ms : cold_ms).push_back(ms);
    prev = out.disparity;
    std::snprintf(buf, sizeof buf, "%s/disp_%06d.%s", f.out_dir.c_str(), frame, f.format.c_str());
    write_disparity(buf, out.height, out.width, out.disparity);
    std::snprintf(buf + 128, 128, "frame %d: %.1f ms (%s)", frame, ms,
                  use_warm ? "warm start" : "full");
    say(buf + 128);
  }
  if (frame == 0) throw Error("no frames read from " + f.left_seq);
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? 0.0 : v[v.size() / 2];
  };
  std::printf("%d frames; per-frame latency: full %.1f ms median over %zu", frame, median(cold_ms),
              cold_ms.size());
  if (!warm_ms.empty())
    std::printf(", warm start %.1f ms median over %zu", median(warm_ms), warm_ms.size());
  std::printf("\n");
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    std::vector<std::string> args(argv + 1, argv + argc);
    if (args.empty() || args[0] == "--help" || args[0] == "-h" || args[0] == "help") {
      std::fputs(kUsage, args.empty() ? stderr : stdout);
      return args.empty() ? 2 : 0;
    }
    if (args[0] == "--version") {
      std::printf("waft-stereo 0.1.0\n");
      return 0;
    }
    for (const auto& a : args)
      if (a == "--help" || a == "-h") {
        std::fputs(kUsage, stdout);
        return 0;
      }
    const Flags f = parse(args);
    if (f.cmd == "devices") return cmd_devices();
    if (f.cmd == "demo") return cmd_demo(f.device, f.tokens, f.width, f.repeat ? f.repeat : 3);
    if (f.cmd == "info") return cmd_info(f);
    if (f.cmd == "convert") return cmd_convert(f);
    if (f.cmd == "video") return cmd_video(f);
    return cmd_run(f);
  } catch (const std::exception& e) {
    std::cerr << "waft-stereo: error: " << e.what() << "\n";
    return 1;
  }
}
