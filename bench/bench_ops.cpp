// waft-bench-ops: GFLOP/s of single kernels on one device, measured from OpenCL events (median of
// --repeat runs after a warm-up), with OpenBLAS in the same process as the GEMM reference when
// it was found at build time. Figures go to bench/RESULTS.md; nothing here asserts a speed.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <iostream>
#include <map>
#include <string>
#include <vector>

#include "host/device.hpp"
#include "host/graph.hpp"
#include "host/ops/attention.hpp"
#include "host/ops/conv2d.hpp"
#include "host/ops/eltwise.hpp"
#include "host/ops/gemm.hpp"
#ifdef WAFT_HAVE_CBLAS
#include <cblas.h>
#endif

using namespace waft;

namespace {

const char* kUsage = R"(waft-bench-ops: GFLOP/s of single kernels

Usage:
  waft-bench-ops gemm M N K [options]        C[M,N] = A[M,K] B[K,N] (+ OpenBLAS side by side)
  waft-bench-ops conv3x3 H W CIN COUT [options]  3x3 stride-1 convolution over a 1xHxWxCIN map
  waft-bench-ops attention B T D [options]   flash attention, heads of 64, over a [B, T, 3D] qkv
  waft-bench-ops suite [options]             the shapes recorded in bench/RESULTS.md
  waft-bench-ops demo [TOKENS WIDTH]         a ViT MLP block (default 2040 x 384) with constant
                                             weights: memory plan, timings, closed-form check

Options:
  --device SPEC     device index or name substring (default: WAFT_DEVICE, first GPU, first CPU)
  --repeat N        timed runs (default 5); the median is reported
  --style cpu|tiled force the kernel style (default: the device's)
  --gemm-tile RxC   CPU GEMM micro-tile, R in 1..8 rows, C in {16, 32} columns
)";

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

struct Options {
  std::string device;
  int repeat = 5;
  std::string style;
  int tile_rows = 0, tile_cols = 0;  // CPU GEMM micro-tile override (0: the device's)
};

// Runs the graph once to warm up, then `repeat` times; returns the median device time of the
// node at `node` in ms.
double time_graph(Graph& g, int repeat, size_t node = 0) {
  g.run();
  std::vector<double> ms;
  for (int r = 0; r < repeat; ++r) {
    g.run();
    ms.push_back(g.node_timings().at(node).ms);
  }
  return median(ms);
}

void apply_style(Graph& g, const Options& o) {
  Tuning t = g.tuning();
  if (o.tile_rows > 0) {
    t.gemm_cpu_rows = o.tile_rows;
    t.gemm_cpu_col_vectors = o.tile_cols / 16;
  }
  g.set_tuning(t);
  if (o.style.empty()) return;
  const KernelStyle s = o.style == "tiled" ? KernelStyle::Tiled : KernelStyle::CPU;
  t.gemm = t.conv = t.attention = s;
  g.set_tuning(t);
}

double bench_blas(int M, int N, int K, int repeat) {
#ifdef WAFT_HAVE_CBLAS
  std::vector<float> a(size_t(M) * K, 0.5f), b(size_t(K) * N, 0.25f), c(size_t(M) * N);
  auto once = [&] {
    cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, M, N, K, 1.f, a.data(), K, b.data(), N,
                0.f, c.data(), N);
  };
  once();
  std::vector<double> ms;
  for (int r = 0; r < repeat; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    once();
    ms.push_back(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  return median(ms);
#else
  (void)M, (void)N, (void)K, (void)repeat;
  return 0;
#endif
}

void bench_gemm(std::shared_ptr<Device> dev, int M, int N, int K, const Options& o) {
  Graph g(dev);
  apply_style(g, o);
  const TensorId x = g.input("x", Shape{1, 1, M, K});
  const auto w = ops::upload_linear(g, "w", std::vector<float>(size_t(N) * K, 0.01f),
                                    std::vector<float>(N, 0.f), N, K);
  g.mark_output(ops::linear(g, "gemm", x, w));
  g.compile();
  g.write(x, std::vector<float>(size_t(M) * K, 1.f));
  const double ms = time_graph(g, o.repeat);
  const double flop = 2.0 * M * N * K;
  std::printf("gemm %dx%dx%d (%s %dx%d): %.3f ms, %.1f GFLOP/s", M, N, K,
              style_name(g.tuning().gemm), g.tuning().gemm_cpu_rows,
              16 * g.tuning().gemm_cpu_col_vectors, ms, flop / ms * 1e-6);
  const double blas = bench_blas(M, N, K, o.repeat);
  if (blas > 0)
    std::printf(" | OpenBLAS %.3f ms, %.1f GFLOP/s | ratio %.2fx", blas, flop / blas * 1e-6,
                blas / ms);
  std::printf("\n");
}

void bench_conv3x3(std::shared_ptr<Device> dev, int H, int W, int CI, int CO, const Options& o) {
  Graph g(dev);
  apply_style(g, o);
  const TensorId x = g.input("x", Shape{1, H, W, CI});
  const auto w = ops::upload_conv2d(g, "w", std::vector<float>(size_t(CO) * CI * 9, 0.01f),
                                    std::vector<float>(CO, 0.f), CO, CI, 3);
  g.mark_output(ops::conv2d(g, "conv", x, w, 1, 1));
  g.compile();
  g.write(x, std::vector<float>(size_t(H) * W * CI, 1.f));
  const double ms = time_graph(g, o.repeat);
  const double flop = 2.0 * H * W * CO * CI * 9;
  std::printf("conv3x3 %dx%d %d->%d (%s): %.3f ms, %.1f GFLOP/s\n", H, W, CI, CO,
              style_name(g.tuning().conv), ms, flop / ms * 1e-6);
}

void bench_attention(std::shared_ptr<Device> dev, int B, int T, int D, const Options& o) {
  Graph g(dev);
  apply_style(g, o);
  const TensorId qkv = g.input("qkv", Shape{B, 1, T, 3 * D});
  g.mark_output(ops::attention(g, "attn", qkv));
  g.compile();
  std::vector<float> v(size_t(B) * T * 3 * D);
  for (size_t i = 0; i < v.size(); ++i) v[i] = float((i * 7919) % 1000) * 1e-3f - 0.5f;
  g.write(qkv, v);
  // The attention node is the last (a packing step may come first); report both together.
  g.run();
  std::vector<double> ms;
  for (int r = 0; r < o.repeat; ++r) {
    g.run();
    double t = 0;
    for (const auto& n : g.node_timings()) t += n.ms;
    ms.push_back(t);
  }
  const double m = median(ms);
  const double flop = 4.0 * B * (D / 64) * double(T) * T * 64;
  std::printf("attention B=%d T=%d D=%d (%s): %.3f ms, %.1f GFLOP/s\n", B, T, D,
              style_name(g.tuning().attention), m, flop / m * 1e-6);
}

int to_int(const std::string& s) {
  char* end = nullptr;
  const long v = std::strtol(s.c_str(), &end, 10);
  if (s.empty() || *end || v <= 0) throw Error("expected a positive integer, got '" + s + "'");
  return static_cast<int>(v);
}

// x + fc2(GELU(fc1(x))) with constant weights: a graph smoke check with a closed-form answer.
int bench_demo(const std::shared_ptr<Device>& dev, int tokens, int width, int repeat) {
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
    std::vector<std::string> pos;
    Options o;
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      auto value = [&]() -> std::string {
        if (i + 1 >= argc) throw Error(a + " needs a value");
        return argv[++i];
      };
      if (a == "--help" || a == "-h") {
        std::fputs(kUsage, stdout);
        return 0;
      } else if (a == "--device") {
        o.device = value();
      } else if (a == "--repeat") {
        o.repeat = to_int(value());
      } else if (a == "--style") {
        o.style = value();
        if (o.style != "cpu" && o.style != "tiled") throw Error("--style expects cpu or tiled");
      } else if (a == "--gemm-tile") {
        const std::string v = value();
        const auto x = v.find('x');
        if (x == std::string::npos) throw Error("--gemm-tile expects RxC, e.g. 6x16");
        o.tile_rows = to_int(v.substr(0, x));
        o.tile_cols = to_int(v.substr(x + 1));
        if (o.tile_rows > 8 || (o.tile_cols != 16 && o.tile_cols != 32))
          throw Error("--gemm-tile: rows 1..8, columns 16 or 32");
      } else if (!a.empty() && a[0] == '-') {
        throw Error("unknown option '" + a + "'");
      } else {
        pos.push_back(a);
      }
    }
    if (pos.empty()) {
      std::fputs(kUsage, stderr);
      return 2;
    }
    auto dev = Device::open(o.device);
    std::printf("device: %s | %s | driver %s\n", dev->info().name.c_str(),
                dev->info().platform_name.c_str(), dev->info().driver_version.c_str());
    if (pos[0] == "gemm" && pos.size() == 4) {
      bench_gemm(dev, to_int(pos[1]), to_int(pos[2]), to_int(pos[3]), o);
    } else if (pos[0] == "attention" && pos.size() == 4) {
      bench_attention(dev, to_int(pos[1]), to_int(pos[2]), to_int(pos[3]), o);
    } else if (pos[0] == "conv3x3" && pos.size() == 5) {
      bench_conv3x3(dev, to_int(pos[1]), to_int(pos[2]), to_int(pos[3]), to_int(pos[4]), o);
    } else if (pos[0] == "demo" && (pos.size() == 1 || pos.size() == 3)) {
      return bench_demo(dev, pos.size() == 3 ? to_int(pos[1]) : 2040,
                        pos.size() == 3 ? to_int(pos[2]) : 384, o.repeat);
    } else if (pos[0] == "suite") {
      // ViT-S shapes at 544x960 (2040 tokens) and square sizes.
      bench_gemm(dev, 2040, 1152, 384, o);
      bench_gemm(dev, 2040, 1536, 384, o);
      bench_gemm(dev, 2040, 384, 1536, o);
      bench_gemm(dev, 1024, 1024, 1024, o);
      bench_gemm(dev, 2048, 2048, 2048, o);
      bench_gemm(dev, 130560, 48, 145, o);      // delta_proj at half resolution, 544x960
      bench_attention(dev, 2, 2041, 384, o);    // the encoder at 544x960 (class token included)
      bench_attention(dev, 1, 8160, 384, o);    // 8,160 tokens
      bench_conv3x3(dev, 34, 60, 384, 384, o);  // transformer-sized: the token grid
      bench_conv3x3(dev, 272, 480, 48, 48, o);  // image-sized: half resolution at 544x960
    } else {
      throw Error("unknown or incomplete command (see --help)");
    }
  } catch (const std::exception& e) {
    std::cerr << "waft-bench-ops: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
