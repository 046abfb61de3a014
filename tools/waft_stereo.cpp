// waft-stereo: the command-line program. It uses only the public API (waft/stereo.hpp), as an
// embedding product would; each subcommand validates its flags and names the one at fault.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "waft/stereo.hpp"

using namespace waft::stereo;
using waft::Error;
namespace fs = std::filesystem;

namespace {

const char* kOverview = R"(waft-stereo: WAFT-Stereo stereo matching on any OpenCL device

Usage:
  waft-stereo run --weights MODEL --left L.png --right R.png --out DISP [options]
        estimate the disparity of a rectified pair
  waft-stereo eval --dataset NAME --root DIR --weights MODEL [options]
        run a benchmark's training pairs and report EPE, BP-X, D1 and RMSE
  waft-stereo video --weights MODEL --left-seq L --right-seq R --out-dir DIR [options]
        one disparity per frame of two image sequences or two video files
  waft-stereo info MODEL [--config CFG.yaml]
        print the resolved architecture, parameter count and iterations
  waft-stereo convert MODEL.pth [--config CFG.yaml] -o MODEL.safetensors [--half]
        merge LoRA and write float32 (or float16) weights with the configuration inside
  waft-stereo devices
        list every OpenCL device with its capabilities and its measured kernel choices
  waft-stereo tune [--arch NAME | --weights MODEL] [--size HxW] [--device D] [--force]
        measure the kernel choices for a device ahead of time (else done on first use)
  waft-stereo --help | COMMAND --help | --version
)";

const char* kModelOptions = R"(
Model options (run, eval, video, info, convert):
  --config CFG.yaml   the official YAML (MAX_DISP, LOSS, TASK, LoRA alpha); without it a
                      converted file's metadata is used, else the official values, with a notice
  --iters T           regression iterations, 1 to 64 (default: len(TASK) of the config)
  --max-disp D        MAX_DISP, positive (default: the config's)
  --lora-alpha A      LoRA alpha for the merge (default: the config's, else 16)
  MODEL is an official .pth (peft LoRA keys unmerged) or a converted .safetensors.
)";

const char* kDeviceOptions = R"(
Device options (run, eval, video):
  --device SPEC       device index (as listed by 'devices') or a case-insensitive substring of
                      "platform / device name"; default: WAFT_DEVICE, else the first GPU, else
                      the first CPU device (PoCL)
  --max-mem MiB       device memory to plan for (default: 90 % of the device's); an input that
                      does not fit is tiled automatically, with a notice
  --precision P       storage of weights and activations on the device: f32 (default) or f16
                      (IEEE half, arithmetic in float: half the device memory and traffic, a
                      small loss of accuracy; any OpenCL 1.2 device)
  --quiet             no progress lines

Environment:
  WAFT_DEVICE       default device spec
  WAFT_CACHE_DIR    compiled-program cache folder ("off" disables; default ~/.cache/waft-stereo)
  WAFT_KERNELS_DIR  load kernels/<family>.cl from this folder instead of the embedded copies
  WAFT_GEMM, WAFT_CONV, WAFT_ATTENTION   force kernel style: cpu | tiled
  WAFT_TUNE         on (default: measure kernel choices on first use) | off | force
  WAFT_TUNE_BUDGET  seconds a process may spend on that measuring (default 60; 0: none
                    measured, stored choices only; "none": no bound)
  WAFT_VERBOSE=1    log program builds and cache hits
)";

const std::map<std::string, const char*> kCommandHelp = {
    {"run", R"(waft-stereo run --weights MODEL --left L.png --right R.png --out DISP [options]

Estimates the disparity of a rectified pair (left image as reference). The images must have the
same size; gray, RGBA and 16-bit images are converted with a notice.

  --weights MODEL     the checkpoint (.pth or .safetensors)
  --left, --right     the images (PNG, JPEG, ... through OpenCV)
  --out DISP          the disparity by extension: .pfm (float32, Middlebury), .npy (float32
                      H x W), .png (16-bit, disparity x 256, KITTI)
  --vis VIS.png       also write the disparity in the turbo colour map (range printed)
  --uncertainty U.png also write a heat map of the uncertainty (0..1)
  --save-iters DIR    also write each iteration's disparity as DIR/iter<i>.pfm
  --calib K.txt       the official calibration: a line with the 3x3 intrinsics (row-major), a
                      line with the baseline in metres; needed by --depth and --cloud
  --depth DEPTH       also write depth = fx * baseline / disparity in metres (.npy or .pfm);
                      0 where the match leaves the right image or the disparity is not positive
  --cloud CLOUD.ply   also write a coloured point cloud (binary PLY) of the pixels with depth in
                      (0, --z-far], back-projected with K, as the authors' demo
  --z-far Z           largest depth kept in the cloud, metres (default 10)
  --repeat N          run N times and print the latency of each (default 1)
  --tile HxW          overlapping tiles of HxW (multiples of 16, larger than 16, step = tile -
                      16), blended with the official Gaussian window; memory bounded by the tile
  --scale F           run at F times the size (0 < F <= 1), outputs resized back
  --hierarchical F1,F2,...  coarse-to-fine scales in (0, 1], increasing, each starting from the
                      previous result (official heirarchical_inference); combinable with --tile
  --budget-ms B       stop iterating once the next iteration would exceed B ms (measured per-
                      iteration latency; untiled runs); the output says how many iterations ran
)"},
    {"eval", R"(waft-stereo eval --dataset NAME --root DIR --weights MODEL [options]

Runs every training pair of a benchmark in its standard layout with a progress bar and reports,
per scene and overall, over all valid pixels and over non-occluded ones: EPE, BP-0.5, BP-1,
BP-2, BP-4 (percent of pixels with error > X px), D1 (percent with error > 3 px and > 5 % of the
ground truth) and RMSE. Valid: 0 < ground truth < 1000 (and mask == 255 for non-occluded).
EPE, BP-X and RMSE are computed per image and averaged over images; D1 is pooled over all
pixels of all images (the authors' conventions).

  --dataset NAME      middlebury | eth3d | kitti2012 | kitti2015
  --root DIR          the dataset folder:
                        middlebury  DIR/MiddEval3/training{Q,H,F}/<scene>/im0.png, im1.png,
                                    disp0GT.pfm, mask0nocc.png
                        eth3d       DIR/two_view_training/<scene>/im0.png, im1.png and
                                    DIR/two_view_training_gt/<scene>/disp0GT.pfm, mask0nocc.png
                        kitti2012   DIR/training/colored_0, colored_1, disp_occ, disp_noc
                        kitti2015   DIR/training/image_2, image_3, disp_occ_0, disp_noc_0
                                    (frames *_10.png; ground truth 16-bit PNG / 256)
  --split Q|H|F       Middlebury resolution (default F)
  --weights MODEL     the checkpoint (.pth or .safetensors)
  --tile HxW|none     tile size (default: the official eval configs: 480x640 for ETH3D and
                      KITTI, none for Middlebury)
  --max-pairs N       evaluate only the first N pairs
  --json FILE         write {"scenes": [{"name", "all": {...}, "noc": {...}}], "all": {...},
                      "noc": {...}} with keys epe, bp-0.5, bp-1, bp-2, bp-4, d1, rmse
  --csv FILE          write one row per scene and subset, and the overall rows
)"},
    {"video",
     R"(waft-stereo video --weights MODEL --left-seq L --right-seq R --out-dir DIR [options]

One disparity per frame of two image sequences (printf patterns such as left/%06d.png) or two
video files, written as DIR/disp_<frame>.<format>.

  --warm-start        start each frame from the previous frame's disparity (no classification
                      step after the first frame); per-frame latency of both modes is printed
  --format F          pfm (default), npy or png (16-bit, disparity x 256)
  --max-frames N      stop after N frames
)"},
    {"info", R"(waft-stereo info MODEL [--config CFG.yaml] [model options]

Prints the resolved architecture (widths, depths, heads, bins, patch sizes, iterations), the
official name when the shapes match one, the parameter count, and the notices and warnings of
the configuration. Needs no device.
)"},
    {"convert", R"(waft-stereo convert MODEL.pth [--config CFG.yaml] -o MODEL.safetensors [--half]

Merges LoRA and writes the weights with the resolved configuration in the metadata, so that run
needs no YAML. --half stores float16 (half the size; the engine computes in float32).
)"},
    {"devices", R"(waft-stereo devices

Lists every OpenCL device of every platform: index, type, versions, compute units, memories,
OpenCL C version, fp16, subgroups, the kernel styles the engine chooses for it, and the kernel
choices measured on it (see tune), with the file they are stored in.
)"},
    {"tune", R"(waft-stereo tune [--arch NAME | --weights MODEL [--config CFG]] [--size HxW]
                 [--device D] [--force]

Measures, on the device, the free parameters of the kernel families (GEMM micro-tiles per shape,
attention blocking, Winograd or direct, convolution pixel blocking) for the shapes a model uses
at an input size, and stores the fastest in the tuning cache (beside the program cache:
WAFT_CACHE_DIR, else ~/.cache/waft-stereo), keyed by device name, driver version and kernel
source. Without tune, the engine measures on first use of each shape (a progress line per shape
on stderr), within WAFT_TUNE_BUDGET seconds a process (default 60; the shapes left keep the
heuristics and are measured by a later process); tune measures every shape, without that bound
unless WAFT_TUNE_BUDGET is set. WAFT_TUNE=off keeps the built-in heuristics, WAFT_TUNE=force
measures again.

  --arch NAME      an official architecture with random weights: dav2s-4 (default), dav2b-4,
                   dav2l-5 (the shapes are what matters, not the values)
  --weights MODEL  or a checkpoint's own shapes
  --size HxW       input size whose shapes are tuned (default 544x960; larger inputs run in
                   tiles of this size or reuse the same choices)
  --device D       device index or name substring (default: WAFT_DEVICE, first GPU, first CPU)
  --force          measure again, replacing stored choices
)"}};

void print_help(const std::string& cmd) {
  auto it = kCommandHelp.find(cmd);
  if (it == kCommandHelp.end()) {
    std::fputs(kOverview, stdout);
    std::fputs(kModelOptions, stdout);
    std::fputs(kDeviceOptions, stdout);
    std::printf("\nwaft-stereo COMMAND --help shows every option of COMMAND.\n");
    return;
  }
  std::fputs(it->second, stdout);
  if (cmd != "devices" && cmd != "tune") std::fputs(kModelOptions, stdout);
  if (cmd == "run" || cmd == "eval" || cmd == "video") std::fputs(kDeviceOptions, stdout);
}

int parse_positive(const std::string& flag, const char* v) {
  char* end = nullptr;
  const long x = std::strtol(v, &end, 10);
  if (!*v || *end || x <= 0 || x > 1 << 24)
    throw Error(flag + " expects a positive integer, got '" + std::string(v) + "'");
  return static_cast<int>(x);
}

double parse_double(const std::string& flag, const char* v) {
  char* end = nullptr;
  const double x = std::strtod(v, &end);
  if (!*v || *end || !std::isfinite(x))
    throw Error(flag + " expects a number, got '" + std::string(v) + "'");
  return x;
}

struct Flags {
  std::string cmd, positional, device, left, right, weights, config, out, vis, uncertainty,
      save_iters, calib, depth, cloud;
  double z_far = 10;
  int repeat = 0;
  int tile_h = 0, tile_w = 0;
  bool tile_none = false;         // eval: --tile none
  double scale = 0;               // 0: not given
  std::vector<double> hierarchy;  // --hierarchical
  double max_mem_mib = 0;         // 0: the device's memory
  double budget_ms = 0;           // --budget-ms
  std::string left_seq, right_seq, out_dir, format = "pfm";
  bool warm_start = false;
  int max_frames = 0;
  std::string dataset, root, split, json, csv;
  int max_pairs = 0;
  bool half = false, quiet = false;
  Precision precision = Precision::F32;  // --precision
  std::string arch;                      // tune --arch
  int size_h = 544, size_w = 960;        // tune --size
  bool force = false;                    // tune --force
  ModelOptions model;
};

Flags parse(const std::vector<std::string>& args) {
  Flags f;
  f.cmd = args[0];
  // Which flags each command accepts: anything else is an error that names it.
  const std::vector<std::string> model = {"--config", "--iters", "--max-disp", "--lora-alpha"};
  const std::vector<std::string> device = {"--device", "--max-mem", "--precision", "--quiet"};
  std::map<std::string, std::vector<std::string>> accepted = {
      {"run",
       {"--left", "--right", "--weights", "-o", "--out", "--output", "--vis", "--uncertainty",
        "--save-iters", "--repeat", "--tile", "--scale", "--hierarchical", "--budget-ms", "--calib",
        "--depth", "--cloud", "--z-far"}},
      {"eval",
       {"--dataset", "--root", "--split", "--weights", "--json", "--csv", "--tile", "--max-pairs"}},
      {"video",
       {"--weights", "--left-seq", "--right-seq", "--out-dir", "--format", "--warm-start",
        "--max-frames"}},
      {"info", {}},
      {"convert", {"-o", "--out", "--output", "--half"}},
      {"devices", {}},
      {"tune", {"--arch", "--weights", "--size", "--device", "--force"}}};
  auto acc = accepted.find(f.cmd);
  if (acc == accepted.end())
    throw Error("unknown command '" + f.cmd + "' (see waft-stereo --help)");
  if (f.cmd != "devices" && f.cmd != "tune")
    acc->second.insert(acc->second.end(), model.begin(), model.end());
  if (f.cmd == "tune") acc->second.push_back("--config");
  if (f.cmd == "run" || f.cmd == "eval" || f.cmd == "video")
    acc->second.insert(acc->second.end(), device.begin(), device.end());
  for (size_t i = 1; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (a.empty() || a[0] != '-') {
      if (!f.positional.empty() || (f.cmd != "info" && f.cmd != "convert"))
        throw Error("unexpected argument '" + a + "' for '" + f.cmd + "'");
      f.positional = a;
      continue;
    }
    if (std::find(acc->second.begin(), acc->second.end(), a) == acc->second.end())
      throw Error("unknown option '" + a + "' for '" + f.cmd + "' (see waft-stereo " + f.cmd +
                  " --help)");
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
      f.model.config = value();
    else if (a == "-o" || a == "--out" || a == "--output")
      f.out = value();
    else if (a == "--vis")
      f.vis = value();
    else if (a == "--tile") {
      const std::string v = value();
      if (f.cmd == "eval" && v == "none") {
        f.tile_none = true;
        continue;
      }
      const auto x = v.find('x');
      char *e1 = nullptr, *e2 = nullptr;
      // Named copies: the end pointers strtol sets must point into strings that still live.
      const std::string hs = x == std::string::npos ? "" : v.substr(0, x);
      const std::string ws = x == std::string::npos ? "" : v.substr(x + 1);
      const long th = x == std::string::npos ? 0 : std::strtol(hs.c_str(), &e1, 10);
      const long tw = x == std::string::npos ? 0 : std::strtol(ws.c_str(), &e2, 10);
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
    } else if (a == "--arch") {
      f.arch = value();
    } else if (a == "--size") {
      const std::string v = value();
      const auto x = v.find('x');
      const std::string hs = x == std::string::npos ? "" : v.substr(0, x);
      const std::string ws = x == std::string::npos ? "" : v.substr(x + 1);
      if (hs.empty() || ws.empty())
        throw Error("--size expects HxW (e.g. 544x960), got '" + v + "'");
      f.size_h = parse_positive(a, hs.c_str());
      f.size_w = parse_positive(a, ws.c_str());
    } else if (a == "--force") {
      f.force = true;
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
    } else if (a == "--precision") {
      const std::string v = value();
      try {
        f.precision = parse_precision(v);
      } catch (const Error&) {
        throw Error("--precision " + v + ": expected f32 or f16");
      }
    } else if (a == "--uncertainty")
      f.uncertainty = value();
    else if (a == "--save-iters")
      f.save_iters = value();
    else if (a == "--calib")
      f.calib = value();
    else if (a == "--depth")
      f.depth = value();
    else if (a == "--cloud")
      f.cloud = value();
    else if (a == "--z-far") {
      f.z_far = parse_double(a, value());
      if (!(f.z_far > 0)) throw Error("--z-far must be positive (metres)");
    } else if (a == "--dataset") {
      f.dataset = value();
      parse_dataset(f.dataset);  // refuse an unknown name before any work
    } else if (a == "--root")
      f.root = value();
    else if (a == "--split") {
      f.split = value();
      if (f.split != "Q" && f.split != "H" && f.split != "F")
        throw Error("--split expects Q, H or F, got '" + f.split + "'");
    } else if (a == "--json")
      f.json = value();
    else if (a == "--csv")
      f.csv = value();
    else if (a == "--max-pairs")
      f.max_pairs = parse_positive(a, value());
    else if (a == "--half")
      f.half = true;
    else if (a == "--quiet")
      f.quiet = true;
    else if (a == "--repeat")
      f.repeat = parse_positive(a, value());
    else if (a == "--iters") {
      const char* v = value();
      char* end = nullptr;
      const long x = std::strtol(v, &end, 10);
      // Zero iterations would return the classification estimate alone: refused as a flag
      // value (the API still allows it, for inspecting that stage).
      if (!*v || *end || x < 1 || x > 64)
        throw Error("--iters expects an integer from 1 to 64, got '" + std::string(v) + "'");
      f.model.iterations = static_cast<int>(x);
    } else if (a == "--max-disp") {
      const double x = parse_double(a, value());
      if (!(x > 0)) throw Error("--max-disp must be positive");
      f.model.max_disp = x;
    } else if (a == "--lora-alpha") {
      f.model.lora_alpha = parse_double(a, value());
    }
  }
  return f;
}

void need(const std::string& v, const char* flag, const std::string& cmd) {
  if (v.empty()) throw Error(cmd + " needs " + flag + " (see waft-stereo " + cmd + " --help)");
}

void print_model_messages(const Model& m) {
  for (const auto& n : m.notices()) std::fprintf(stderr, "notice: %s\n", n.c_str());
  for (const auto& w : m.warnings()) std::fprintf(stderr, "warning: %s\n", w.c_str());
}

std::string lower_extension(const std::string& path) {
  std::string e = fs::path(path).extension().string();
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
  const auto dir = fs::path(path).parent_path();
  if (!dir.empty() && !fs::is_directory(dir))
    throw Error(std::string(flag) + " " + path + ": folder " + dir.string() + " does not exist");
}

// Writes text through a temporary file renamed into place.
void write_text(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp);
    out << text;
    if (!out) {
      std::remove(tmp.c_str());
      throw Error(path + ": cannot write");
    }
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) {
    std::remove(tmp.c_str());
    throw Error(path + ": cannot write (" + ec.message() + ")");
  }
}

EngineOptions engine_options(const Flags& f) {
  EngineOptions eo;
  eo.device = f.device;
  eo.tile_height = f.tile_h;
  eo.tile_width = f.tile_w;
  eo.scales = !f.hierarchy.empty() ? f.hierarchy : std::vector<double>{f.scale > 0 ? f.scale : 1.0};
  eo.max_device_mib = f.max_mem_mib;
  eo.precision = f.precision;
  return eo;
}

int cmd_devices() {
  const auto all = devices();
  if (all.empty()) {
    std::cerr << "waft-stereo: no OpenCL device found (install an ICD, e.g. pocl-opencl-icd)\n";
    return 1;
  }
  for (const auto& d : all) {
    std::printf("%d: %s\n", d.index, d.name.c_str());
    std::printf("   platform       %s (%s)\n", d.platform.c_str(), d.platform_version.c_str());
    std::printf("   type           %s\n", d.type.c_str());
    std::printf("   version        %s, driver %s\n", d.version.c_str(), d.driver_version.c_str());
    std::printf("   OpenCL C       %s\n", d.opencl_c_version.c_str());
    std::printf("   compute units  %u\n", d.compute_units);
    std::printf("   global memory  %.2f GiB (max buffer %.2f GiB)\n",
                d.global_mem_bytes / 1073741824.0, d.max_alloc_bytes / 1073741824.0);
    std::printf("   local memory   %.0f KiB (%s)\n", d.local_mem_bytes / 1024.0,
                d.local_mem_dedicated ? "dedicated" : "global memory");
    std::printf("   work-group     %zu\n", d.max_work_group_size);
    std::printf("   fp16           %s\n", d.fp16 ? "yes (cl_khr_fp16)" : "no");
    std::printf("   subgroups      %s\n", d.subgroups ? "yes" : "no");
    std::printf("   kernel styles  %s\n", d.kernel_styles.c_str());
    if (!d.worker_threads.empty()) std::printf("   worker threads %s\n", d.worker_threads.c_str());
    if (!d.tuning_file.empty()) {
      std::printf("   tuned          %zu choice%s in %s%s\n", d.tuned.size(),
                  d.tuned.size() == 1 ? "" : "s", d.tuning_file.c_str(),
                  d.tuned.empty() ? " (none yet: measured on first use, or waft-stereo tune)" : "");
      for (const auto& t : d.tuned) std::printf("     %s\n", t.c_str());
    }
  }
  return 0;
}

int cmd_tune(const Flags& f) {
  if (!f.arch.empty() && !f.weights.empty()) throw Error("give --arch or --weights, not both");
  if (f.force) ::setenv("WAFT_TUNE", "force", 1);
  // Ahead of time every shape is measured: no first-use budget unless one is asked for.
  if (const char* v = std::getenv("WAFT_TUNE_BUDGET"); !v || !*v)
    ::setenv("WAFT_TUNE_BUDGET", "none", 1);
  if (const char* v = std::getenv("WAFT_TUNE"); v && std::string(v) == "off")
    throw Error("WAFT_TUNE=off disables tuning: unset it to run waft-stereo tune");
  const auto t0 = std::chrono::steady_clock::now();
  const Model model = f.weights.empty()
                          ? Model::official_architecture(f.arch.empty() ? "dav2s-4" : f.arch)
                          : Model::load(f.weights, f.model);
  EngineOptions eo;
  eo.device = f.device;
  Engine engine(model, eo);
  std::fprintf(stderr, "tuning %s at %dx%d on %s\n",
               model.name().empty() ? "the model" : model.name().c_str(), f.size_h, f.size_w,
               engine.device().name.c_str());
  engine.prepare(f.size_h, f.size_w);
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  for (const auto& d : devices()) {
    if (d.index != engine.device().index) continue;
    std::printf("%s: %zu stored choices in %s\n", d.name.c_str(), d.tuned.size(),
                d.tuning_file.c_str());
    for (const auto& t : d.tuned) std::printf("  %s\n", t.c_str());
    break;
  }
  std::printf("tuned in %.1f s (graph builds included)\n", s);
  return 0;
}

int cmd_info(const Flags& f) {
  need(f.positional, "MODEL", "info");
  const Model m = Model::load(f.positional, f.model);  // shapes and config only: no device
  print_model_messages(m);
  std::printf("file:         %s (%s, %zu tensors)\n", f.positional.c_str(), m.format().c_str(),
              m.tensors());
  std::fputs(m.describe().c_str(), stdout);
  return 0;
}

int cmd_convert(const Flags& f) {
  need(f.positional, "MODEL.pth", "convert");
  need(f.out, "-o MODEL.safetensors", "convert");
  check_output(f.out, {".safetensors"}, "-o");
  std::fprintf(stderr, "reading %s\n", f.positional.c_str());
  const Model m = Model::load(f.positional, f.model);
  print_model_messages(m);
  std::fprintf(stderr, "merged LoRA into %d modules (rank %d, alpha %g); writing %s (%s)\n",
               m.lora_modules_merged(), m.lora_rank(), m.lora_alpha(), f.out.c_str(),
               f.half ? "float16" : "float32");
  m.save_safetensors(f.out, f.half);
  return 0;
}

Image load_pair_image(const std::string& path) {
  Image i = load_image(path);
  for (const auto& n : i.notices) std::fprintf(stderr, "notice: %s\n", n.c_str());
  return i;
}

int cmd_run(const Flags& f) {
  need(f.left, "--left", "run");
  need(f.right, "--right", "run");
  need(f.weights, "--weights", "run");
  need(f.out, "--out DISP", "run");
  check_output(f.out, {".pfm", ".npy", ".png"}, "--out");
  check_output(f.vis, {".png", ".jpg", ".jpeg", ".bmp"}, "--vis");
  check_output(f.uncertainty, {".png", ".jpg", ".jpeg", ".bmp"}, "--uncertainty");
  check_output(f.depth, {".npy", ".pfm"}, "--depth");
  check_output(f.cloud, {".ply"}, "--cloud");
  if ((!f.depth.empty() || !f.cloud.empty()) && f.calib.empty())
    throw Error("--depth and --cloud need --calib K.txt (intrinsics and baseline)");
  if (f.budget_ms > 0 && (f.tile_h || f.scale > 0 || !f.hierarchy.empty()))
    throw Error("--budget-ms works on untiled, unscaled runs only");
  auto say = [&](const std::string& s) {
    if (!f.quiet) std::fprintf(stderr, "%s\n", s.c_str());
  };
  char buf[256];
  std::optional<Calibration> calib;
  if (!f.calib.empty()) calib = read_calibration(f.calib);
  const Image left = load_pair_image(f.left), right = load_pair_image(f.right);
  if (left.height != right.height || left.width != right.width)
    throw Error("the images differ in size: " + f.left + " is " + std::to_string(left.width) + "x" +
                std::to_string(left.height) + ", " + f.right + " is " +
                std::to_string(right.width) + "x" + std::to_string(right.height));
  auto t = std::chrono::steady_clock::now();
  const Model model = Model::load(f.weights, f.model);
  print_model_messages(model);
  if (!f.uncertainty.empty() && model.iterations() == 0)
    throw Error("--uncertainty needs at least one iteration (--iters >= 1)");
  const double load_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count();
  Engine engine(model, engine_options(f));
  say("device: " + engine.device().name + " (" + engine.device().platform + ")");
  say("input: " + std::to_string(left.width) + "x" + std::to_string(left.height));
  std::snprintf(buf, sizeof buf, "loaded %s (%s, %zu parameters, T = %d) in %.0f ms",
                f.weights.c_str(), model.name().empty() ? "custom" : model.name().c_str(),
                model.parameters(), model.iterations(), load_ms);
  say(buf);
  const Plan plan = engine.prepare(left.height, left.width);
  if (plan.tiled || plan.tiles_per_level.size() > 1 || (f.scale > 0 && f.scale != 1)) {
    std::string levels;
    const auto& scales = engine_options(f).scales;
    for (size_t l = 0; l < plan.tiles_per_level.size(); ++l) {
      std::snprintf(buf, sizeof buf, "%s%g (%d tile%s)", l ? ", " : "", scales[l],
                    plan.tiles_per_level[l], plan.tiles_per_level[l] == 1 ? "" : "s");
      levels += buf;
    }
    std::snprintf(buf, sizeof buf, "levels: %s; %.1f MiB of activations at once, built in %.0f ms",
                  levels.c_str(), plan.peak_device_bytes / 1048576.0, plan.build_ms);
  } else {
    std::snprintf(
        buf, sizeof buf,
        "graph: %zu kernels, %.1f MiB of activations (%.1f MiB without reuse), built in %.0f ms",
        plan.kernels, plan.peak_device_bytes / 1048576.0, plan.sum_device_bytes / 1048576.0,
        plan.build_ms);
  }
  say(buf);
  RunOptions ro;
  ro.budget_ms = f.budget_ms;
  Result out;
  const int runs = std::max(1, f.repeat);
  for (int r = 0; r < runs; ++r) {
    out = engine.run(left, right, ro);
    if (r == 0)
      for (const auto& n : out.notices) std::fprintf(stderr, "notice: %s\n", n.c_str());
    std::snprintf(buf, sizeof buf, "inference %d: %.1f ms, %d of %d iterations", r + 1,
                  out.latency_ms, out.iterations_run, model.iterations());
    std::string line = buf;
    for (const auto& st : out.stages) {
      std::snprintf(buf, sizeof buf, " | %s %.1f", st.name.c_str(), st.ms);
      line += buf;
    }
    say(out.stages.empty() ? line : line + " (device ms per stage)");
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
    write_colormap(f.uncertainty, out.height, out.width, out.uncertainty, 0.f, 1.f);
    say("wrote " + f.uncertainty + " (turbo, uncertainty 0 to 1)");
  }
  if (!f.save_iters.empty()) {
    fs::create_directories(f.save_iters);
    for (size_t i = 0; i < out.iterations.size(); ++i) {
      const std::string p = f.save_iters + "/iter" + std::to_string(i) + ".pfm";
      write_disparity(p, out.height, out.width, out.iterations[i]);
      say("wrote " + p);
    }
  }
  if (calib) {
    const std::vector<float> depth =
        disparity_to_depth(out.height, out.width, out.disparity, *calib);
    if (!f.depth.empty()) {
      write_disparity(f.depth, out.height, out.width, depth);
      say("wrote " + f.depth + " (depth in metres, 0 where unknown)");
    }
    if (!f.cloud.empty()) {
      const size_t n =
          write_point_cloud(f.cloud, out.height, out.width, depth, left.rgb, *calib, f.z_far);
      std::snprintf(buf, sizeof buf, "wrote %s (%zu points with depth in (0, %g] m)",
                    f.cloud.c_str(), n, f.z_far);
      say(buf);
    }
  }
  return 0;
}

nlohmann::json metrics_json(const Metrics& m) {
  return {{"epe", m.epe},  {"bp-0.5", m.bp05}, {"bp-1", m.bp1},  {"bp-2", m.bp2},
          {"bp-4", m.bp4}, {"d1", m.d1},       {"rmse", m.rmse}, {"valid_pixels", m.valid}};
}

int cmd_eval(const Flags& f) {
  need(f.dataset, "--dataset", "eval");
  need(f.root, "--root DIR", "eval");
  need(f.weights, "--weights", "eval");
  check_output(f.json, {".json"}, "--json");
  check_output(f.csv, {".csv"}, "--csv");
  const Dataset ds = parse_dataset(f.dataset);
  std::vector<Sample> samples = find_samples(ds, f.root, f.split);
  if (f.max_pairs && size_t(f.max_pairs) < samples.size()) samples.resize(size_t(f.max_pairs));
  const Model model = Model::load(f.weights, f.model);
  print_model_messages(model);
  EngineOptions eo = engine_options(f);
  if (!f.tile_h && !f.tile_none) {
    const auto [th, tw] = default_eval_tile(ds);
    eo.tile_height = th;
    eo.tile_width = tw;
  }
  Engine engine(model, eo);
  if (!f.quiet) {
    std::fprintf(stderr, "device: %s (%s)\n", engine.device().name.c_str(),
                 engine.device().platform.c_str());
    std::fprintf(
        stderr, "%s: %zu pairs under %s%s\n", f.dataset.c_str(), samples.size(), f.root.c_str(),
        eo.tile_height
            ? (", tiles " + std::to_string(eo.tile_height) + "x" + std::to_string(eo.tile_width))
                  .c_str()
            : "");
  }
  struct Row {
    std::string name;
    Metrics all, noc;
  };
  std::vector<Row> rows;
  const auto t0 = std::chrono::steady_clock::now();
  for (size_t i = 0; i < samples.size(); ++i) {
    const Sample& s = samples[i];
    const GroundTruth gt = load_ground_truth(s);
    const Image l = load_image(s.left), r = load_image(s.right);
    if (l.height != gt.height || l.width != gt.width)
      throw Error(s.gt_all + ": ground truth is " + std::to_string(gt.width) + "x" +
                  std::to_string(gt.height) + ", the image " + std::to_string(l.width) + "x" +
                  std::to_string(l.height));
    if (l.height != r.height || l.width != r.width)
      throw Error(s.name + ": the images differ in size");
    const Result res = engine.run(l, r);
    rows.push_back({s.name, image_metrics(res.disparity, gt, gt.valid_all),
                    image_metrics(res.disparity, gt, gt.valid_noc)});
    if (!f.quiet) {
      // A progress bar on stderr, redrawn in place; the final table goes to stdout.
      const double el =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      const int width = 24, done = int(width * (i + 1) / samples.size());
      std::fprintf(stderr, "\r[%s%s] %zu/%zu %-20.20s EPE %7.3f  %.1f s elapsed, ~%.0f s left",
                   std::string(size_t(done), '#').c_str(),
                   std::string(size_t(width - done), '.').c_str(), i + 1, samples.size(),
                   s.name.c_str(), rows.back().all.epe, el,
                   el / double(i + 1) * double(samples.size() - i - 1));
      if (i + 1 == samples.size()) std::fprintf(stderr, "\n");
    }
  }
  std::vector<Metrics> all, noc;
  for (const Row& r : rows) {
    all.push_back(r.all);
    noc.push_back(r.noc);
  }
  const Metrics total_all = aggregate_metrics(all), total_noc = aggregate_metrics(noc);
  // The table: one line per scene and subset, then the overall lines.
  std::printf("%-24s %-4s %9s %8s %8s %8s %8s %8s %9s\n", "scene", "set", "EPE", "BP-0.5", "BP-1",
              "BP-2", "BP-4", "D1", "RMSE");
  auto line = [](const std::string& name, const char* set, const Metrics& m) {
    std::printf("%-24.24s %-4s %9.4f %8.3f %8.3f %8.3f %8.3f %8.3f %9.4f\n", name.c_str(), set,
                m.epe, m.bp05, m.bp1, m.bp2, m.bp4, m.d1, m.rmse);
  };
  for (const Row& r : rows) {
    line(r.name, "all", r.all);
    line(r.name, "noc", r.noc);
  }
  line("overall", "all", total_all);
  line("overall", "noc", total_noc);
  std::printf("(BP-X and D1 in percent; EPE, BP-X and RMSE averaged over images, D1 pooled)\n");
  if (!f.json.empty()) {
    nlohmann::json j;
    j["dataset"] = f.dataset;
    j["split"] = ds == Dataset::Middlebury ? (f.split.empty() ? "F" : f.split) : "";
    j["weights"] = f.weights;
    j["scenes"] = nlohmann::json::array();
    for (const Row& r : rows)
      j["scenes"].push_back(
          {{"name", r.name}, {"all", metrics_json(r.all)}, {"noc", metrics_json(r.noc)}});
    j["all"] = metrics_json(total_all);
    j["noc"] = metrics_json(total_noc);
    write_text(f.json, j.dump(2) + "\n");
    if (!f.quiet) std::fprintf(stderr, "wrote %s\n", f.json.c_str());
  }
  if (!f.csv.empty()) {
    std::ostringstream c;
    c.precision(8);
    c << "scene,set,epe,bp-0.5,bp-1,bp-2,bp-4,d1,rmse,valid_pixels\n";
    auto row = [&](const std::string& name, const char* set, const Metrics& m) {
      c << name << "," << set << "," << m.epe << "," << m.bp05 << "," << m.bp1 << "," << m.bp2
        << "," << m.bp4 << "," << m.d1 << "," << m.rmse << "," << m.valid << "\n";
    };
    for (const Row& r : rows) {
      row(r.name, "all", r.all);
      row(r.name, "noc", r.noc);
    }
    row("overall", "all", total_all);
    row("overall", "noc", total_noc);
    write_text(f.csv, c.str());
    if (!f.quiet) std::fprintf(stderr, "wrote %s\n", f.csv.c_str());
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
  const Model model = Model::load(f.weights, f.model);
  print_model_messages(model);
  Engine engine(model, engine_options(f));
  say("device: " + engine.device().name + " (" + engine.device().platform + ")");
  fs::create_directories(f.out_dir);
  std::vector<float> prev;
  std::vector<double> cold_ms, warm_ms;
  char buf[256];
  auto to_image = [](const cv::Mat& bgr) {
    cv::Mat rgb, f32;
    cv::cvtColor(bgr, rgb, bgr.channels() == 1 ? cv::COLOR_GRAY2RGB : cv::COLOR_BGR2RGB);
    rgb.convertTo(f32, CV_32F, rgb.depth() == CV_16U ? 1.0 / 257.0 : 1.0);
    Image i;
    i.height = rgb.rows;
    i.width = rgb.cols;
    i.rgb.assign(f32.ptr<float>(), f32.ptr<float>() + f32.total() * 3);
    return i;
  };
  int frame = 0, height = 0, width = 0;
  for (;; ++frame) {
    if (f.max_frames && frame >= f.max_frames) break;
    cv::Mat l, r;
    if (!lcap.read(l) || !rcap.read(r)) break;
    if (l.size() != r.size())
      throw Error("frame " + std::to_string(frame) + ": left and right differ in size");
    if (frame == 0) {
      height = l.rows;
      width = l.cols;
      engine.prepare(height, width, f.warm_start);  // no graph build inside a timed frame
      say("size " + std::to_string(width) + "x" + std::to_string(height) + ", graphs built");
    } else if (l.rows != height || l.cols != width) {
      throw Error("frame " + std::to_string(frame) + " changes size");
    }
    const bool use_warm = f.warm_start && !prev.empty();
    RunOptions ro;
    if (use_warm) ro.disparity_init = &prev;
    const Result out = engine.run(to_image(l), to_image(r), ro);
    (use_warm ? warm_ms : cold_ms).push_back(out.latency_ms);
    prev = out.disparity;
    std::snprintf(buf, sizeof buf, "%s/disp_%06d.%s", f.out_dir.c_str(), frame, f.format.c_str());
    write_disparity(buf, out.height, out.width, out.disparity);
    std::snprintf(buf + 128, 128, "frame %d: %.1f ms (%s)", frame, out.latency_ms,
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
    if (args.empty()) {
      std::fputs(kOverview, stderr);
      return 2;
    }
    if (args[0] == "--help" || args[0] == "-h" || args[0] == "help") {
      print_help(args.size() > 1 ? args[1] : "");
      return 0;
    }
    if (args[0] == "--version") {
      std::printf("waft-stereo %s\n", version());
      return 0;
    }
    for (const auto& a : args)
      if (a == "--help" || a == "-h") {
        print_help(args[0]);
        return 0;
      }
    const Flags f = parse(args);
    if (f.cmd == "devices") return cmd_devices();
    if (f.cmd == "tune") return cmd_tune(f);
    if (f.cmd == "info") return cmd_info(f);
    if (f.cmd == "convert") return cmd_convert(f);
    if (f.cmd == "video") return cmd_video(f);
    if (f.cmd == "eval") return cmd_eval(f);
    return cmd_run(f);
  } catch (const std::exception& e) {
    std::cerr << "waft-stereo: error: " << e.what() << "\n";
    return 1;
  }
}
