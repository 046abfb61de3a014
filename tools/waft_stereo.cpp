// waft-stereo: the command-line program. Subcommands grow with the engine; each one validates
// its flags and names the one at fault.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <string>
#include <vector>

#include "host/device.hpp"
#include "host/graph.hpp"
#include "host/ops/eltwise.hpp"
#include "host/ops/gemm.hpp"
#include "host/tuning.hpp"

using namespace waft;

namespace {

const char* kUsage = R"(waft-stereo: WAFT-Stereo stereo matching on any OpenCL device

Usage:
  waft-stereo devices                 list every OpenCL device with its capabilities
  waft-stereo demo [options]          build and run a small transformer-MLP graph, print the
                                      memory plan and per-kernel timings
  waft-stereo --help | --version

Options:
  --device SPEC   device index (as listed by 'devices') or a case-insensitive substring of
                  "platform / device name"; default: WAFT_DEVICE, else the first GPU, else the
                  first CPU device (PoCL)
  --tokens N      demo: number of tokens (default 2040, the 544x960 ViT-S grid)
  --width C       demo: channels (default 384)
  --repeat N      demo: timed runs after one warm-up (default 3)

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
    const std::string cmd = args[0];
    std::string device;
    int tokens = 2040, width = 384, repeat = 3;
    for (size_t i = 1; i < args.size(); ++i) {
      const std::string& a = args[i];
      auto value = [&]() -> const char* {
        if (i + 1 >= args.size()) throw Error(a + " needs a value");
        return args[++i].c_str();
      };
      if (a == "--help" || a == "-h") {
        std::fputs(kUsage, stdout);
        return 0;
      } else if (a == "--device") {
        device = value();
      } else if (a == "--tokens" && cmd == "demo") {
        tokens = parse_positive(a, value());
      } else if (a == "--width" && cmd == "demo") {
        width = parse_positive(a, value());
      } else if (a == "--repeat" && cmd == "demo") {
        repeat = parse_positive(a, value());
      } else {
        throw Error("unknown option '" + a + "' for '" + cmd + "' (see waft-stereo --help)");
      }
    }
    if (cmd == "devices") return cmd_devices();
    if (cmd == "demo") return cmd_demo(device, tokens, width, repeat);
    throw Error("unknown command '" + cmd + "' (see waft-stereo --help)");
  } catch (const std::exception& e) {
    std::cerr << "waft-stereo: error: " << e.what() << "\n";
    return 1;
  }
}
