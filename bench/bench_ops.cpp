// waft-bench-ops: GFLOP/s of single kernels on one device, measured from OpenCL events (median of
// --repeat runs after a warm-up), with OpenBLAS in the same process as the GEMM reference when
// it was found at build time. Figures go to bench/RESULTS.md; nothing here asserts a speed.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <tuple>
#include <vector>

#include "host/device.hpp"
#include "host/graph.hpp"
#include "host/ops/attention.hpp"
#include "host/ops/channels.hpp"
#include "host/ops/conv2d.hpp"
#include "host/ops/conv_transpose.hpp"
#include "host/ops/convex_upsample.hpp"
#include "host/ops/eltwise.hpp"
#include "host/ops/gemm.hpp"
#include "host/ops/image.hpp"
#include "host/ops/instancenorm.hpp"
#include "host/ops/layernorm.hpp"
#include "host/ops/layout.hpp"
#include "host/ops/op_util.hpp"
#include "host/ops/resize.hpp"
#include "host/ops/softmax.hpp"
#include "host/ops/upconv.hpp"
#include "host/ops/warp.hpp"
#include "host/peak.hpp"
#include "host/scoped_env.hpp"
#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#endif
#include <atomic>
#include <cstring>
#include <thread>
#ifdef WAFT_HAVE_CBLAS
#include <cblas.h>
#endif

using namespace waft;

namespace {

const char* kUsage = R"(waft-bench-ops: GFLOP/s of single kernels

Usage:
  waft-bench-ops gemm M N K [options]        C[M,N] = A[M,K] B[K,N] (+ OpenBLAS side by side)
  waft-bench-ops conv3x3 H W CIN COUT [options]  3x3 convolution (pad 1) over a 1xHxWxCIN map
  waft-bench-ops attention B T D [options]   flash attention, heads of 64, over a [B, T, 3D] qkv
  waft-bench-ops qkv B T D [options]         the q|k|v projection (D -> 3D) and the attention:
                                             linear + attention against ops::qkv_attention
                                             (keys and values packed by the projection)
  waft-bench-ops suite [options]             the shapes recorded in bench/RESULTS.md
  waft-bench-ops upconv H W C F S            a transposed conv (k = stride = S, C -> C) on an
                                             H x W token grid, then a 3x3 conv to F channels:
                                             the two ops against ops::upconv3x3, interleaved
  waft-bench-ops peak [options]              FP32 FMA throughput and copy bandwidth of the device
                                             (kernels/peak.cl), beside a native FMA loop and
                                             memcpy on the host's cores; stores them in the cache
                                             (each figure the highest measured on the device)
  waft-bench-ops memory [H W C]              the memory-bound kernels on a network map (default
                                             136 x 240 x 48: half resolution at 272x480) beside
                                             a plain copy of the same map, in interleaved rounds:
                                             GB/s and the share of the copy's and of the device's
                                             copy bandwidth (waft-bench's bytes: tensor arguments);
                                             for the softmax and SiLU kernels also the time of
                                             their exponentials alone (floor ms) and the share
                                             of the copy bandwidth that floor allows (reach)
  waft-bench-ops demo [TOKENS WIDTH]         a ViT MLP block (default 2040 x 384) with constant
                                             weights: memory plan, timings, closed-form check

Options:
  --device SPEC     device index or name substring (default: WAFT_DEVICE, first GPU, first CPU)
  --repeat N        timed runs (default 5); the median is reported
  --style cpu|tiled force the kernel style (default: the device's)
  --gemm-tile RxC   CPU GEMM micro-tile, R in 1..12 rows, C in {16, 32, 48, 64} columns
  --attn-block QxK  CPU attention blocking: Q in {4, 6, 8, 12} queries x K in {16, 32} keys
  --act A           gemm: the layer's activation, none (default), gelu or silu
  --winograd M      conv3x3: also Winograd F(M x M, 3x3), M = 2, 4 or 6, timed interleaved with
                    the direct kernel (GFLOP/s are direct-equivalent: direct FLOPs / time)
  --stride S        conv3x3: stride 1 (default) or 2 (pad 1 either way)
  --conv-px LIST    conv3x3: the direct kernel at each of these pixel blockings (2, 3, 4, 6, 8
                    output pixels a work-item, e.g. 2,3,4), timed interleaved
  --wino-runs LIST  conv3x3 with --winograd: one Winograd path for each of these counts of
                    runs of tiles sharing one pass over the transformed weights (1 to 16, e.g.
                    1,2,3,4; default: the device's rule, ops::winograd_run_group), interleaved;
                    the count asked, fewer where a row has fewer runs or the scratch is full
  --kernels-b DIR   gemm, conv3x3, attention, memory: each path again with the kernel sources
                    of DIR (as WAFT_KERNELS_DIR=DIR gives them, on a second context with its
                    own programs), labelled [B] and timed interleaved with the built-in ones
                    (memory: with its time against the built-in one's, B/A): an A/B of a
                    kernel edit in one process, where two processes' timings differ by more
                    than the edit on a loaded host
  --residual        conv3x3: add a residual map (a second input, as the network's ResNet blocks'
                    skips) in the epilogue of every path; the host writes it before each run
  --in-place        conv3x3 with --residual: each path also writing its output over the residual
                    (as the memory plan does where the residual dies), labelled [in place]
)";

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

struct Options {
  std::string device;
  int repeat = 5;
  std::string style;
  int tile_rows = 0, tile_cols = 0;     // CPU GEMM micro-tile override (0: the device's)
  int winograd = 0;                     // conv3x3: also time Winograd F(m x m, 3x3)
  int stride = 1;                       // conv3x3: the stride (2: direct only)
  std::vector<int> conv_px;             // conv3x3: direct kernel at each of these pixel blockings
  std::vector<int> wino_groups;         // conv3x3 --winograd: runs a pass over U, one path each
  int attn_queries = 0, attn_keys = 0;  // CPU attention blocking override (0: the device's)
  ops::Act act = ops::Act::None;        // gemm: the layer's activation (--act)
  bool residual = false;                // conv3x3: a residual input added in the epilogue
  bool in_place = false;                // conv3x3 --residual: also the output over the residual
  std::string kernels_b;                // --kernels-b: a folder of kernel sources for [B] paths
  std::shared_ptr<Device> device_b;     // their device (its own context and program cache)
};

void apply_style(Graph& g, const Options& o) {
  Tuning t = g.tuning();
  if (o.tile_rows > 0) {
    t.gemm_cpu_rows = o.tile_rows;
    t.gemm_cpu_col_vectors = o.tile_cols / 16;
  }
  if (o.attn_queries > 0) {
    t.attn_cpu_queries = o.attn_queries;
    t.attn_cpu_key_vectors = o.attn_keys / 16;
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

// Host data for an input of a path's graph.
using InputData = std::vector<std::pair<TensorId, const std::vector<float>*>>;

// One variant of a kernel comparison: its own graph on the same data, output y, device times;
// rewrite: inputs the host writes again before each run (a residual that an in-place path
// overwrites). A path of kernels from another folder (--kernels-b) is built, add_path()
// included, within that folder's kernels_dir_scope().
struct Path {
  Path(std::string label_, const std::shared_ptr<Device>& dev)
      : label(std::move(label_)), g(std::make_unique<Graph>(dev)) {}
  std::string label;
  std::unique_ptr<Graph> g;
  TensorId y = kNoTensor;
  std::vector<double> ms;
  InputData rewrite;
};

// WAFT_KERNELS_DIR = dir for the scope (kernel_source() reads it at each program build, an
// upload's tuning included); an empty dir leaves it as it is.
ScopedEnv kernels_dir_scope(const std::string& dir) {
  return ScopedEnv("WAFT_KERNELS_DIR", dir.empty() ? std::getenv("WAFT_KERNELS_DIR") : dir.c_str());
}

// The sides of an A/B: the built-in kernels on `dev`, and with --kernels-b those of that folder
// on its own device (whose program cache is not the first one's, which keys programs by family
// and options only).
struct Side {
  std::shared_ptr<Device> dev;
  std::string kernels_dir, suffix;
};
std::vector<Side> sides(std::shared_ptr<Device> dev, const Options& o) {
  std::vector<Side> v{{std::move(dev), "", ""}};
  if (!o.kernels_b.empty()) v.push_back({o.device_b, o.kernels_b, " [B]"});
  return v;
}

// Finishes a path's graph (y marked, compiled, x and the extra inputs written, one warm-up run)
// and adds it.
void add_path(std::vector<Path>& paths, Path p, TensorId x, const std::vector<float>& xv,
              const InputData& extra = {}) {
  p.g->mark_output(p.y);
  p.g->compile();
  p.g->write(x, xv);
  for (const auto& [t, v] : extra) p.g->write(t, *v);
  p.g->run();
  paths.push_back(std::move(p));
}

// Runs every path once per round, `repeat` rounds (interleaved, so that other load falls on all
// alike); a run's time is the sum of its nodes'.
void time_paths(std::vector<Path>& paths, int repeat) {
  for (int r = 0; r < repeat; ++r)
    for (auto& p : paths) {
      for (const auto& [t, v] : p.rewrite) p.g->write(t, *v);
      p.g->run();
      double ms = 0;
      for (const auto& t : p.g->node_timings()) ms += t.ms;
      p.ms.push_back(ms);
    }
}

// " label ms, GFLOP/s" per path (flop: the arithmetic counted for all), then each later path's
// speed against the first and its largest difference from the first's output (and the largest
// |output|, with_peak).
void print_paths(const std::vector<Path>& paths, double flop, bool with_peak) {
  const double ms0 = median(paths[0].ms);
  const auto ref = paths[0].g->read(paths[0].y);
  for (size_t i = 0; i < paths.size(); ++i) {
    const double ms = median(paths[i].ms);
    std::printf("%s %s %.3f ms, %.1f GFLOP/s", i ? " |" : "", paths[i].label.c_str(), ms,
                flop / ms * 1e-6);
    if (i == 0) continue;
    const auto b = paths[i].g->read(paths[i].y);
    double diff = 0, peak = 0;
    for (size_t j = 0; j < ref.size(); ++j) {
      diff = std::max(diff, double(std::fabs(ref[j] - b[j])));
      peak = std::max(peak, double(std::fabs(ref[j])));
    }
    std::printf(", %.2fx, max |diff| %.2g", ms0 / ms, diff);
    if (with_peak) std::printf(" of max |y| %.2g", peak);
  }
  std::printf("\n");
}

void bench_gemm(std::shared_ptr<Device> dev, int M, int N, int K, const Options& o) {
  const double flop = 2.0 * M * N * K;
  const std::string act = o.act == ops::Act::None ? "" : std::string(" + ") + ops::act_name(o.act);
  const std::vector<float> xv(size_t(M) * K, 1.f);
  std::vector<Path> paths;  // with --kernels-b: the built-in kernels and the folder's, interleaved
  std::string tile;
  for (const Side& side : sides(dev, o)) {
    const ScopedEnv dir = kernels_dir_scope(side.kernels_dir);  // uploads may build (tuning) too
    Path p("gemm" + side.suffix, side.dev);
    apply_style(*p.g, o);
    const TensorId x = p.g->input("x", Shape{1, 1, M, K});
    const auto w = ops::upload_linear(*p.g, "w", std::vector<float>(size_t(N) * K, 0.01f),
                                      std::vector<float>(N, 0.f), N, K, o.act);
    if (tile.empty()) tile = w.tile.valid() ? w.tile.str() : "tiled";
    p.y = ops::linear(*p.g, "gemm", x, w);
    add_path(paths, std::move(p), x, xv);
  }
  time_paths(paths, o.repeat);
  std::printf("gemm %dx%dx%d%s (%s %s):", M, N, K, act.c_str(),
              style_name(paths[0].g->tuning().gemm), tile.c_str());
  if (paths.size() > 1) {
    print_paths(paths, flop, true);
    return;
  }
  const double ms = median(paths[0].ms);
  std::printf(" %.3f ms, %.1f GFLOP/s", ms, flop / ms * 1e-6);
  const double blas = bench_blas(M, N, K, o.repeat);
  if (blas > 0)
    std::printf(" | OpenBLAS %.3f ms, %.1f GFLOP/s | ratio %.2fx", blas, flop / blas * 1e-6,
                blas / ms);
  std::printf("\n");
}

// With --winograd M, the direct kernel and F(M x M, 3x3) on the same data; with --conv-px, the
// direct kernel at each pixel blocking; with --residual, each adds a residual map (as large as
// the output, so that it comes from memory as the network's skips do). All paths are timed
// interleaved in one run; GFLOP/s are direct-equivalent (the direct convolution's FLOPs over the
// time).
void bench_conv3x3(std::shared_ptr<Device> dev, int H, int W, int CI, int CO, const Options& o) {
  const int S = o.stride, Ho = ops::conv2d_out_size(H, 3, S, 1),
            Wo = ops::conv2d_out_size(W, 3, S, 1);
  std::vector<float> xv(size_t(H) * W * CI), wv(size_t(CO) * CI * 9), rv;
  for (size_t i = 0; i < xv.size(); ++i) xv[i] = float((i * 7919) % 1000) * 1e-3f - 0.5f;
  if (o.residual) rv.resize(size_t(Ho) * Wo * CO);
  for (size_t i = 0; i < rv.size(); ++i) rv[i] = float((i * 6151) % 1000) * 1e-3f - 0.5f;
  for (size_t i = 0; i < wv.size(); ++i) wv[i] = (float((i * 104729) % 1000) * 1e-3f - 0.5f) * 0.1f;
  std::vector<Path> paths;
  // One path each: the direct kernel (at each --conv-px blocking, else the device's) and the
  // Winograd kernel (at each --wino-runs count, else the device's rule).
  struct Variant {
    int m = 0;      // Winograd F(m x m, 3x3); 0: the direct kernel
    int px = 0;     // direct: output pixels a work-item (0: the device's)
    int group = 0;  // Winograd: runs of tiles a pass over U (0: ops::winograd_run_group's rule)
  };
  std::vector<Variant> variants;
  if (o.conv_px.empty()) variants.push_back({});
  for (int px : o.conv_px) variants.push_back({0, px, 0});
  if (o.winograd) {
    if (o.wino_groups.empty()) variants.push_back({o.winograd, 0, 0});
    for (int group : o.wino_groups) variants.push_back({o.winograd, 0, group});
  }
  for (const Side& side : sides(dev, o))
    for (bool in_place : {false, true})
      for (const auto& [m, px, group] : variants) {
        if (in_place && !o.in_place) continue;
        const ScopedEnv dir =
            kernels_dir_scope(side.kernels_dir);  // uploads may build (tuning) too
        Path p((m ? "winograd F(" + std::to_string(m) + ",3)" +
                        (group ? " runs " + std::to_string(group) : std::string())
                : px ? "direct px " + std::to_string(px)
                     : "direct") +
                   (in_place ? " [in place]" : "") + side.suffix,
               side.dev);
        apply_style(*p.g, o);
        Tuning t = p.g->tuning();
        t.conv_winograd = m;
        t.winograd_run_group = group;
        if (px && !m) {
          for (int& v : t.conv_cpu_pixels) v = px;
          t.conv_cpu_pixels_forced = true;
        }
        p.g->set_tuning(t);
        const TensorId x = p.g->input("x", Shape{1, H, W, CI});
        const auto w =
            ops::upload_conv2d(*p.g, "w", wv, std::vector<float>(CO, 0.f), CO, CI, 3, S, 1);
        ops::ConvEpilogue e;
        InputData extra;
        if (o.residual) {
          e.residual = p.g->input("r", Shape{1, Ho, Wo, CO});
          extra.push_back({e.residual, &rv});
          p.rewrite = extra;
        }
        if (in_place) {
          ops::conv2d_into(*p.g, "conv", x, 0, w, S, 1, e.residual, 0, e);
          p.y = e.residual;
        } else {
          p.y = ops::conv2d(*p.g, "conv", x, w, S, 1, e);
        }
        add_path(paths, std::move(p), x, xv, extra);
      }
  time_paths(paths, o.repeat);
  std::printf("conv3x3 %dx%d %d->%d stride %d%s (%s):", H, W, CI, CO, S,
              o.residual ? " + residual" : "", style_name(paths[0].g->tuning().conv));
  print_paths(paths, 2.0 * Ho * Wo * CO * CI * 9, false);
}

// The DPT's resize layer and scratch conv: ConvTranspose2d(k = s = S) then a 3x3 conv (no bias)
// on a token grid H x W (C -> C -> F channels), as the two ops (the 3x3 conv by the device's
// Winograd choice) and as ops::upconv3x3, timed interleaved. GFLOP/s count the two ops'
// arithmetic for both.
void bench_upconv(std::shared_ptr<Device> dev, int H, int W, int C, int F, int S,
                  const Options& o) {
  std::vector<float> xv(size_t(H) * W * C), wt(size_t(C) * C * S * S), bt(C), w3(size_t(F) * C * 9);
  for (size_t i = 0; i < xv.size(); ++i) xv[i] = float((i * 7919) % 1000) * 1e-3f - 0.5f;
  for (size_t i = 0; i < wt.size(); ++i) wt[i] = (float((i * 104729) % 1000) * 1e-3f - 0.5f) * 0.1f;
  for (size_t i = 0; i < bt.size(); ++i) bt[i] = float(i % 7) * 0.01f;
  for (size_t i = 0; i < w3.size(); ++i) w3[i] = (float((i * 7727) % 1000) * 1e-3f - 0.5f) * 0.1f;
  std::vector<Path> paths;
  for (bool fused : {false, true}) {
    Path p(fused ? "upconv3x3" : "conv_transpose + conv3x3", dev);
    apply_style(*p.g, o);
    const TensorId x = p.g->input("x", Shape{1, H, W, C});
    if (fused) {
      p.y =
          ops::upconv3x3(*p.g, "up", x, ops::upload_upconv3x3(*p.g, "up", wt, bt, w3, C, C, F, S));
    } else {
      const auto tw = ops::upload_conv_transpose(*p.g, "t", wt, bt, C, C, S);
      const auto cw = ops::upload_conv2d(*p.g, "c", w3, {}, F, C, 3, 1, 1);
      p.y = ops::conv2d(*p.g, "c", ops::conv_transpose(*p.g, "t", x, tw), cw, 1, 1);
    }
    add_path(paths, std::move(p), x, xv);
  }
  time_paths(paths, o.repeat);
  const double pixels = double(H) * S * W * S;
  std::printf("upconv %dx%d tokens, %d -> %d -> %d, s = %d (%s):", H, W, C, C, F, S,
              style_name(paths[0].g->tuning().conv));
  print_paths(paths, 2.0 * pixels * C * C + 2.0 * pixels * 9.0 * C * F, true);
}

// The attention node is the last of its graph (a packing step may come first): a path's time is
// both together. With --kernels-b, the built-in kernels and the folder's, interleaved.
void bench_attention(std::shared_ptr<Device> dev, int B, int T, int D, const Options& o) {
  std::vector<float> v(size_t(B) * T * 3 * D);
  for (size_t i = 0; i < v.size(); ++i) v[i] = float((i * 7919) % 1000) * 1e-3f - 0.5f;
  std::vector<Path> paths;
  for (const Side& side : sides(dev, o)) {
    const ScopedEnv dir = kernels_dir_scope(side.kernels_dir);
    Path p("attention" + side.suffix, side.dev);
    apply_style(*p.g, o);
    const TensorId qkv = p.g->input("qkv", Shape{B, 1, T, 3 * D});
    p.y = ops::attention(*p.g, "attn", qkv);
    add_path(paths, std::move(p), qkv, v);
  }
  time_paths(paths, o.repeat);
  const double flop = 4.0 * B * (D / 64) * double(T) * T * 64;
  const char* style = style_name(paths[0].g->tuning().attention);
  if (paths.size() == 1) {
    const double m = median(paths[0].ms);
    std::printf("attention B=%d T=%d D=%d (%s): %.3f ms, %.1f GFLOP/s\n", B, T, D, style, m,
                flop / m * 1e-6);
    return;
  }
  std::printf("attention B=%d T=%d D=%d (%s):", B, T, D, style);
  print_paths(paths, flop, true);
}

// A ViT block's q|k|v projection and attention over B x T tokens of width D: the linear op then
// ops::attention (whose CPU form packs the keys and values in a pass of its own) against
// ops::qkv_attention (the projection's epilogue writes them packed), timed interleaved.
void bench_qkv(std::shared_ptr<Device> dev, int B, int T, int D, const Options& o) {
  std::vector<float> xv(size_t(B) * T * D), wv(size_t(3) * D * D), bv(3 * D);
  for (size_t i = 0; i < xv.size(); ++i) xv[i] = float((i * 7919) % 1000) * 1e-3f - 0.5f;
  for (size_t i = 0; i < wv.size(); ++i) wv[i] = (float((i * 104729) % 1000) * 1e-3f - 0.5f) * 0.2f;
  for (size_t i = 0; i < bv.size(); ++i) bv[i] = float(i % 7) * 0.01f;
  std::vector<Path> paths;
  for (bool fused : {false, true}) {
    Path p(fused ? "qkv_attention" : "linear + attention", dev);
    apply_style(*p.g, o);
    const TensorId x = p.g->input("x", Shape{B, 1, T, D});
    const auto w = ops::upload_linear(*p.g, "attn.qkv", wv, bv, 3 * D, D);
    p.y = fused ? ops::qkv_attention(*p.g, "attn", x, w)
                : ops::attention(*p.g, "attn", ops::linear(*p.g, "attn.qkv", x, w));
    add_path(paths, std::move(p), x, xv);
  }
  time_paths(paths, o.repeat);
  std::printf("qkv + attention B=%d T=%d D=%d (%s):", B, T, D,
              style_name(paths[0].g->tuning().attention));
  print_paths(paths, 2.0 * B * T * 3.0 * D * D + 4.0 * B * (D / 64) * double(T) * T * 64, true);
}

int to_int(const std::string& s) {
  char* end = nullptr;
  const long v = std::strtol(s.c_str(), &end, 10);
  if (s.empty() || *end || v <= 0) throw Error("expected a positive integer, got '" + s + "'");
  return static_cast<int>(v);
}

// "AxB" as two integers, for the options that take a pair.
std::pair<int, int> two_ints(const std::string& flag, const std::string& v, const char* form) {
  const auto x = v.find('x');
  if (x == std::string::npos) throw Error(flag + " expects " + form);
  return {to_int(v.substr(0, x)), to_int(v.substr(x + 1))};
}

// --- native reference for `peak` ---------------------------------------------------------------
// The FMA loop a C++ programmer would write for this CPU: one thread per core, each running
// independent chains of register-resident vector FMAs (x = x * a + b) chosen at run time from
// what the CPU supports. The OpenCL figure of kernels/peak.cl is checked against it each run.

#if defined(__x86_64__) || defined(__i386__)
// 16 zmm accumulators + 2 operands of 32 registers: 16 chains cover the 4-cycle latency of 2
// FMA pipes. 512 flops per iteration.
__attribute__((target("avx512f"))) float fma_loop_avx512(long iters) {
  const __m512 a = _mm512_set1_ps(0.999999f), b = _mm512_set1_ps(1e-7f);
  // clang-format off
#define WAFT_ACC(i) __m512 x##i = _mm512_set1_ps(0.01f * (i + 1));
  WAFT_ACC(0) WAFT_ACC(1) WAFT_ACC(2) WAFT_ACC(3) WAFT_ACC(4) WAFT_ACC(5) WAFT_ACC(6) WAFT_ACC(7)
  WAFT_ACC(8) WAFT_ACC(9) WAFT_ACC(10) WAFT_ACC(11) WAFT_ACC(12) WAFT_ACC(13) WAFT_ACC(14)
  WAFT_ACC(15)
#undef WAFT_ACC
  for (long i = 0; i < iters; ++i) {
#define WAFT_FMA(i) x##i = _mm512_fmadd_ps(x##i, a, b);
    WAFT_FMA(0) WAFT_FMA(1) WAFT_FMA(2) WAFT_FMA(3) WAFT_FMA(4) WAFT_FMA(5) WAFT_FMA(6)
    WAFT_FMA(7) WAFT_FMA(8) WAFT_FMA(9) WAFT_FMA(10) WAFT_FMA(11) WAFT_FMA(12) WAFT_FMA(13)
    WAFT_FMA(14) WAFT_FMA(15)
#undef WAFT_FMA
  }
  // clang-format on
  const __m512 s =
      _mm512_add_ps(_mm512_add_ps(_mm512_add_ps(_mm512_add_ps(x0, x1), _mm512_add_ps(x2, x3)),
                                  _mm512_add_ps(_mm512_add_ps(x4, x5), _mm512_add_ps(x6, x7))),
                    _mm512_add_ps(_mm512_add_ps(_mm512_add_ps(x8, x9), _mm512_add_ps(x10, x11)),
                                  _mm512_add_ps(_mm512_add_ps(x12, x13), _mm512_add_ps(x14, x15))));
  // (Not _mm512_reduce_add_ps: GCC 12's header warns -Wuninitialized inside it.)
  float v[16];
  _mm512_storeu_ps(v, s);
  float t = 0;
  for (float x : v) t += x;
  return t;
}

// 12 ymm accumulators + 2 operands of 16 registers. 192 flops per iteration.
__attribute__((target("avx2,fma"))) float fma_loop_avx2(long iters) {
  const __m256 a = _mm256_set1_ps(0.999999f), b = _mm256_set1_ps(1e-7f);
  // clang-format off
#define WAFT_ACC(i) __m256 x##i = _mm256_set1_ps(0.01f * (i + 1));
  WAFT_ACC(0) WAFT_ACC(1) WAFT_ACC(2) WAFT_ACC(3) WAFT_ACC(4) WAFT_ACC(5) WAFT_ACC(6) WAFT_ACC(7)
  WAFT_ACC(8) WAFT_ACC(9) WAFT_ACC(10) WAFT_ACC(11)
#undef WAFT_ACC
  for (long i = 0; i < iters; ++i) {
#define WAFT_FMA(i) x##i = _mm256_fmadd_ps(x##i, a, b);
    WAFT_FMA(0) WAFT_FMA(1) WAFT_FMA(2) WAFT_FMA(3) WAFT_FMA(4) WAFT_FMA(5) WAFT_FMA(6)
    WAFT_FMA(7) WAFT_FMA(8) WAFT_FMA(9) WAFT_FMA(10) WAFT_FMA(11)
#undef WAFT_FMA
  }
  // clang-format on
  __m256 s = _mm256_add_ps(_mm256_add_ps(_mm256_add_ps(x0, x1), _mm256_add_ps(x2, x3)),
                           _mm256_add_ps(_mm256_add_ps(x4, x5), _mm256_add_ps(x6, x7)));
  s = _mm256_add_ps(s, _mm256_add_ps(_mm256_add_ps(x8, x9), _mm256_add_ps(x10, x11)));
  float v[8];
  _mm256_storeu_ps(v, s);
  return v[0] + v[1] + v[2] + v[3] + v[4] + v[5] + v[6] + v[7];
}
#endif

// Any other CPU: 8 scalar chains (the compiler's fma() of the target's default ISA).
float fma_loop_scalar(long iters) {
  float x[8] = {0.01f, 0.02f, 0.03f, 0.04f, 0.05f, 0.06f, 0.07f, 0.08f};
  for (long i = 0; i < iters; ++i)
    for (float& v : x) v = std::fma(v, 0.999999f, 1e-7f);
  return x[0] + x[1] + x[2] + x[3] + x[4] + x[5] + x[6] + x[7];
}

struct NativeFma {
  const char* isa;
  double flops_per_iter;
  float (*loop)(long);
};

NativeFma native_fma() {
#if defined(__x86_64__) || defined(__i386__)
  if (__builtin_cpu_supports("avx512f")) return {"avx512f, 16 x zmm", 512, fma_loop_avx512};
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma"))
    return {"avx2+fma, 12 x ymm", 192, fma_loop_avx2};
#endif
  return {"scalar fma, 8 chains", 16, fma_loop_scalar};
}

// Runs f(thread index) on `threads` threads released together; returns the wall time in ms
// from the release to the last thread's end.
template <class F>
double run_threads(int threads, F f) {
  std::atomic<bool> go{false};
  std::atomic<int> ready{0};
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t)
    pool.emplace_back([&, t] {
      ++ready;
      while (!go.load(std::memory_order_acquire)) std::this_thread::yield();
      f(t);
    });
  while (ready.load() < threads) std::this_thread::yield();
  const auto t0 = std::chrono::steady_clock::now();
  go.store(true, std::memory_order_release);
  for (auto& th : pool) th.join();
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

struct Figures {
  double best = 0, median = 0;
};

Figures summarise(const std::vector<double>& v) {
  return {*std::max_element(v.begin(), v.end()), median(v)};
}

// GFLOP/s of the native loop on `threads` threads, each running it about target_ms.
Figures native_fma_gflops(int threads, int repeat, double target_ms = 150) {
  const NativeFma n = native_fma();
  std::atomic<float> sink{0};
  long iters = 1 << 20;
  const double ms = run_threads(1, [&](int) { sink = sink + n.loop(iters); });
  iters = std::max(1L << 16, static_cast<long>(iters * target_ms / std::max(ms, 1e-3)));
  std::vector<double> g;
  for (int r = 0; r < repeat; ++r) {
    const double t = run_threads(threads, [&](int) { sink = sink + n.loop(iters); });
    g.push_back(n.flops_per_iter * iters * threads / (t * 1e6));
  }
  if (!std::isfinite(sink.load())) std::printf("(native FMA loop diverged)\n");
  return summarise(g);
}

// memcpy of `bytes` split over `threads` threads, GB/s counting read + write.
Figures native_copy_gbps(size_t bytes, int threads, int repeat) {
  std::vector<char> src(bytes, 1), dst(bytes, 0);
  const size_t part = bytes / threads;
  auto copy = [&](int t) { std::memcpy(dst.data() + t * part, src.data() + t * part, part); };
  run_threads(threads, copy);
  std::vector<double> g;
  for (int r = 0; r < repeat; ++r)
    g.push_back(2.0 * double(part) * threads / (run_threads(threads, copy) * 1e6));
  return summarise(g);
}

// The OpenCL kernels and the native loop in alternating rounds, so that a change of load on a
// shared machine hits both; the best of all rounds is reported and stored for waft-bench.
int bench_peak(const std::shared_ptr<Device>& dev, int repeat) {
  const DeviceInfo& di = dev->info();
  const bool cpu = di.device_class == DeviceClass::CPU;
  // The host's cores are the device's only when the device is this CPU: PoCL runs one thread
  // per compute unit, so the native loop gets as many.
  const int threads = static_cast<int>(di.compute_units);
  PeakOptions po;
  po.repeat = repeat;
  PeakFigures best;
  Figures nat, one, mem;
  std::vector<double> cl_medians, bw_medians;
  const int rounds = 3;
  for (int r = 0; r < rounds; ++r) {
    const PeakFigures p = measure_peak(*dev, po);
    std::printf(
        "round %d: OpenCL FMA %.1f GFLOP/s (median %.1f of %d), copy %.1f GB/s (median %.1f)",
        r + 1, p.gflops, p.gflops_median, p.runs, p.gbps, p.gbps_median);
    const PeakFigures before = best;
    best = p;  // the sizes and the time of the last round, the best figures of all
    best.gflops = std::max(before.gflops, p.gflops);
    best.gbps = std::max(before.gbps, p.gbps);
    cl_medians.push_back(p.gflops_median);
    bw_medians.push_back(p.gbps_median);
    if (cpu) {
      const Figures n = native_fma_gflops(threads, repeat);
      std::printf(" | native FMA %.1f (median %.1f)", n.best, n.median);
      nat.best = std::max(nat.best, n.best);
      nat.median = std::max(nat.median, n.median);
    }
    std::printf("\n");
  }
  best.gflops_median = median(cl_medians);
  best.gbps_median = median(bw_medians);
  best.runs = rounds * repeat;
  std::printf(
      "OpenCL (kernels/peak.cl, %u compute units): FMA %.1f GFLOP/s (best of %d runs; median of "
      "the "
      "rounds' medians %.1f), copy %.1f GB/s (%.1f; 2 x %.0f MiB, read + write counted)\n",
      di.compute_units, best.gflops, best.runs, best.gflops_median, best.gbps, best.gbps_median,
      best.copy_bytes / 1048576.0);
  const PeakFigures stored = store_peak(*dev, best);
  if (!stored.cache_file.empty()) {
    std::printf("stored in %s", stored.cache_file.c_str());
    // The file keeps each figure's highest measurement (host/peak.hpp store_peak).
    if (stored.kept_stored_gflops)
      std::printf("; the FMA figure stored before is higher and is kept: %.1f GFLOP/s (%s)",
                  stored.gflops, stored.measured_utc.c_str());
    if (stored.kept_stored_gbps)
      std::printf(
          "; the copy figure stored before is higher and is kept: %.1f GB/s (%s)", stored.gbps,
          (stored.copy_measured_utc.empty() ? stored.measured_utc : stored.copy_measured_utc)
              .c_str());
    std::printf("\n");
  }
  if (!cpu) return 0;
  one = native_fma_gflops(1, repeat);
  mem = native_copy_gbps(best.copy_bytes, threads, repeat);
  std::printf(
      "native (%s): FMA %.1f GFLOP/s on %d threads (best of %d runs), %.1f on 1 thread; memcpy "
      "%.1f GB/s (median %.1f)\n",
      native_fma().isa, nat.best, threads, rounds * repeat, one.best, mem.best, mem.median);
  const double ratio = best.gflops / nat.best;
  std::printf("OpenCL / native FMA: %.3f (%s)%s; OpenCL copy / memcpy: %.3f\n", ratio,
              ratio >= 0.9 ? "reaches 90 % of the native loop" : "BELOW 90 % of the native loop",
              ratio > 1.1 ? " (above it by more than 10 %: the load changed, measure again)" : "",
              best.gbps / mem.best);
  return 0;
}

// Nanoseconds per value of kernels/exp_floor.cl with FLOOR_FN = fn (exp16_nonpos or silu16) on
// this device: the best of `repeat` runs of a launch calibrated to some 20 ms, every compute
// unit busy.
double exp_floor_ns(const std::shared_ptr<Device>& dev, const std::string& fn, int repeat) {
  const bool cpu = peak_lanes(dev->info()) > 1;  // CPU-style devices (host/peak.cpp)
  const size_t local = cpu ? 1 : 64;
  const size_t items = size_t(dev->info().compute_units) * (cpu ? 8 : 2048) / local * local;
  std::vector<float> v(1024);
  for (size_t i = 0; i < v.size(); ++i) v[i] = -8.f + 8.f * float(i % 97) / 97.f;
  // A graph of the one launch at `iters` (the count is an argument, fixed when it is built).
  const auto graph = [&](int iters) {
    auto g = std::make_unique<Graph>(dev);
    const TensorId src = g->input("src", Shape{1, 1, 1, 1024}, DType::F32);
    const TensorId out = g->tensor("out", Shape{1, 1, 1, int(16 * items)}, DType::F32);
    add_exp_floor(*g, fn, iters, src, out, items, local);
    g->mark_output(out);
    g->compile();
    g->write(src, v);
    g->run();  // builds the program the first time
    return g;
  };
  const auto run = [](Graph& g) {
    g.run();
    return g.node_timings().at(0).ms;
  };
  int iters = 1;
  double ms = run(*graph(iters));
  while (ms < 2 && iters < (1 << 20)) ms = run(*graph(iters *= 4));
  iters = int(std::clamp(iters * 20.0 / std::max(ms, 1e-3), 1.0, double(1 << 24)));
  const auto g = graph(iters);
  double best = 1e300;
  for (int r = 0; r < repeat; ++r) best = std::min(best, run(*g));
  return best * 1e6 / (double(items) * iters * 64 * 16);
}

// The memory-bound kernels on one network map, each in its own graph, timed in interleaved
// rounds beside a plain channel copy of the same map (the machine's load changes from second to
// second; ratios within a round do not). Bytes as waft-bench counts them: the tensor arguments
// of every node of the graph (inputs once, outputs once).
// With --kernels-b, every case again with the kernel sources of that folder ([B], its own
// device), each right after its built-in twin in the rounds, and its time against the twin's.
int bench_memory(const std::shared_ptr<Device>& dev, int H, int W, int C, int repeat,
                 const Options& o) {
  if (H < 8 || W < 8 || C < 1) throw Error("memory: H and W at least 8, C at least 1");
  struct Case {
    std::string what;
    std::unique_ptr<Graph> g;
    std::vector<double> ms;
    double bytes = 0;
    // Exponentials and SiLUs the kernels evaluate (their formulas: kernels/*.cl), for the
    // arithmetic floor beside the copy's.
    double exps = 0, silus = 0;
    int twin = -1;  // a [B] case: the index of its built-in twin
  };
  std::vector<Case> cases;
  // The exponential counts below follow the variant the device gets: the *_cpu kernels compute
  // the convex weights once a low-resolution pixel and reuse the picked exponential; the GPU
  // ones once an output value and once more for the pick.
  const bool cpu_kernels = Graph(dev).tuning().conv == KernelStyle::CPU;
  auto fill = [](Graph& g, TensorId t, float lo, float hi, unsigned seed) {
    std::vector<float> v(g.shape(t).numel());
    for (size_t i = 0; i < v.size(); ++i)
      v[i] = lo + (hi - lo) * float((i * 7919 + seed * 104729) % 1000) * 1e-3f;
    g.write(t, v);
  };
  auto add_case = [&](const std::string& what, const std::function<void(Graph&)>& build,
                      double exps = 0, double silus = 0) {
    const int first = int(cases.size());
    for (const Side& side : sides(dev, o)) {
      const ScopedEnv dir = kernels_dir_scope(side.kernels_dir);
      Case c{what + side.suffix,
             std::make_unique<Graph>(side.dev),
             {},
             0,
             exps,
             silus,
             side.kernels_dir.empty() ? -1 : first};
      build(*c.g);
      c.g->compile();
      for (size_t i = 0; i < c.g->nodes().size(); ++i) c.bytes += c.g->node_bytes(i);
      cases.push_back(std::move(c));
    }
  };
  const std::string map = std::to_string(H) + "x" + std::to_string(W);
  const std::string full = std::to_string(2 * H) + "x" + std::to_string(2 * W);
  add_case("copy " + map + "x" + std::to_string(C) + " (reference)", [&](Graph& g) {
    const TensorId x = g.input("x", Shape{1, H, W, C});
    const TensorId y = g.tensor("y", Shape{1, H, W, C});
    ops::copy_channels(g, "copy", x, {}, y, 0);
    g.mark_output(y);
    fill(g, x, -1, 1, 1);
  });
  add_case(
      "instance_norm + SiLU " + map + "x" + std::to_string(C),
      [&](Graph& g) {
        const TensorId x = g.input("x", Shape{1, H, W, C});
        g.mark_output(ops::instance_norm(g, "in", x, 1e-5f, ops::Act::Silu));
        fill(g, x, -2, 3, 2);
      },
      0, double(H) * W * C);
  add_case("instance_norm " + map + "x" + std::to_string(C), [&](Graph& g) {
    const TensorId x = g.input("x", Shape{1, H, W, C});
    g.mark_output(ops::instance_norm(g, "in", x, 1e-5f, ops::Act::None));
    fill(g, x, -2, 3, 2);
  });
  add_case("add " + map + "x" + std::to_string(C), [&](Graph& g) {
    const TensorId a = g.input("a", Shape{1, H, W, C}), b = g.input("b", Shape{1, H, W, C});
    g.mark_output(ops::add(g, "add", a, b));
    fill(g, a, -1, 1, 3);
    fill(g, b, -1, 1, 4);
  });
  add_case(
      "SiLU " + map + "x" + std::to_string(C),
      [&](Graph& g) {
        const TensorId x = g.input("x", Shape{1, H, W, C});
        g.mark_output(ops::silu(g, "silu", x));
        fill(g, x, -4, 4, 5);
      },
      0, double(H) * W * C);
  add_case("layer_norm 2040 tokens x 384", [&](Graph& g) {
    const TensorId x = g.input("x", Shape{1, 1, 2040, 384});
    std::vector<float> gamma(384), beta(384);
    for (int c = 0; c < 384; ++c) gamma[c] = 1.f + 0.01f * c, beta[c] = 0.1f - 0.001f * c;
    g.mark_output(ops::layer_norm(g, "ln", x, ops::upload_layer_norm(g, "w", gamma, beta), 1e-6f));
    fill(g, x, -2, 3, 15);
  });
  add_case("bilinear x2 -> " + map + "x" + std::to_string(C), [&](Graph& g) {
    const TensorId x = g.input("x", Shape{1, H / 2, W / 2, C});
    g.mark_output(ops::resize_bilinear(g, "up", x, H, W));
    fill(g, x, -1, 1, 6);
  });
  // The encoder's first layer: the padded pair (3 channels, at twice this map) resized to the
  // 14/16 grid, 2H x 2W -> 14(2H/16) x 14(2W/16).
  add_case("bilinear 2 x " + full + "x3 -> 14/16", [&](Graph& g) {
    const TensorId x = g.input("x", Shape{2, 2 * H, 2 * W, 3});
    g.mark_output(ops::resize_bilinear(g, "resize14", x, 14 * (2 * H / 16), 14 * (2 * W / 16)));
    fill(g, x, -2, 2, 16);
  });
  // The encoder's input: both images (RGB 0..255, at twice this map) normalised into one batch.
  add_case("normalize_pad 2 x " + full + "x3 -> batch", [&](Graph& g) {
    const Shape img{1, 2 * H, 2 * W, 3};
    const TensorId l = g.input("left", img), r = g.input("right", img);
    const ops::Padding pad = ops::pad_to_multiple(img.h, img.w);
    const TensorId batch = g.tensor("batch", Shape{2, pad.padded_h(img.h), pad.padded_w(img.w), 3});
    ops::normalize_pad_into(g, "normalize.left", l, pad, batch, 0, 2);
    ops::normalize_pad_into(g, "normalize.right", r, pad, batch, 1, 2);
    g.mark_output(batch);
    fill(g, l, 0, 255, 17);
    fill(g, r, 0, 255, 18);
  });
  add_case("copy3d 2 x " + map + "x" + std::to_string(C) + " -> side by side", [&](Graph& g) {
    const TensorId x = g.input("x", Shape{2, H, W, C});
    const TensorId y = g.tensor("y", Shape{1, H, W, 2 * C});
    ops::copy3d(g, "pair", x, {0, H * W * C, C}, y, {0, C, 2 * C}, 2, H * W, C);
    g.mark_output(y);
    fill(g, x, -1, 1, 7);
  });
  add_case("disp_warp " + map + "x" + std::to_string(C), [&](Graph& g) {
    const TensorId f = g.input("f", Shape{1, H, W, C}), d = g.input("d", Shape{1, H, W, 1});
    g.mark_output(ops::disp_warp(g, "warp", f, d));
    fill(g, f, -1, 1, 8);
    // A smooth disparity, as a real one: 5 to 35 px across the width, 1 px of wobble.
    std::vector<float> dv(size_t(H) * W);
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x)
        dv[size_t(y) * W + x] = 5.f + 30.f * x / W + std::sin(0.1f * (x + y));
    g.write(d, dv);
  });
  for (int cc : {1, 4, 41})
    add_case(
        "convex_upsample " + map + "x" + std::to_string(cc) + " -> " + full,
        [&](Graph& g) {
          const TensorId x = g.input("x", Shape{1, H, W, cc}), m = g.input("m", Shape{1, H, W, 36});
          g.mark_output(ops::convex_upsample(g, "up", x, m, {0.25f, 1.f}));
          fill(g, x, -1, 1, 10);
          fill(g, m, -8, 8, 11);
        },
        36.0 * H * W * (cpu_kernels ? 1 : cc));  // four nine-way softmaxes a pixel (x C on GPUs)
  // The iterations' disparity (x2) and info upsampled with one mask, one launch on CPUs.
  add_case(
      "convex_upsample pair " + map + "x1 + x4 -> " + full,
      [&](Graph& g) {
        const TensorId d = g.input("d", Shape{1, H, W, 1}),
                       info = g.input("info", Shape{1, H, W, 4});
        const TensorId m = g.input("m", Shape{1, H, W, 36});
        const TensorId d_up = g.tensor("d_up", Shape{1, 2 * H, 2 * W, 1});
        const TensorId info_up = g.tensor("info_up", Shape{1, 2 * H, 2 * W, 4});
        g.mark_output(d_up);
        g.mark_output(info_up);
        ops::convex_upsample_shared(g, "up", m, 0, 0.25f,
                                    {{d, {}, d_up, 0, 2.f}, {info, {}, info_up, 0, 1.f}});
        fill(g, d, 0, 100, 10);
        fill(g, info, -1, 1, 10);
        fill(g, m, -8, 8, 11);
      },
      36.0 * H * W * (cpu_kernels ? 1 : 5));
  add_case("crop " + full + "x1 by 8 px", [&](Graph& g) {
    const TensorId x = g.input("x", Shape{1, 2 * H, 2 * W, 1});
    g.mark_output(ops::crop(g, "crop", x, 4, 4, 2 * H - 8, 2 * W - 8));
    fill(g, x, -1, 1, 12);
  });
  add_case(
      "softmax_pick 2 of " + full + "x4",
      [&](Graph& g) {
        const TensorId x = g.input("x", Shape{1, 2 * H, 2 * W, 4});
        g.mark_output(ops::softmax_pick(g, "pick", x, {0, 2}, 0));
        fill(g, x, -4, 4, 13);
      },
      (cpu_kernels ? 2.0 : 3.0) * (2 * H) * (2 * W));  // a two-channel range a pixel
  add_case(
      "soft_argmax " + map + "x41",
      [&](Graph& g) {
        const TensorId x = g.input("x", Shape{1, H, W, 41});
        g.mark_output(ops::soft_argmax(g, "argmax", x, 1.f));
        fill(g, x, -4, 4, 14);
      },
      41.0 * H * W);
  for (auto& c : cases) c.g->run();  // builds and warms every program first
  for (int r = 0; r < repeat; ++r)
    for (auto& c : cases) {
      c.g->run();
      double t = 0;
      for (const auto& n : c.g->node_timings()) t += n.ms;
      c.ms.push_back(t);
    }
  const PeakFigures peak = device_peak(*dev);
  const double copy_gbps = cases[0].bytes / median(cases[0].ms) * 1e-6;
  // The arithmetic floor: a kernel whose exponentials alone take longer than the copy of its
  // bytes at half the copy's speed cannot reach half the copy bandwidth without cheaper ones.
  const double exp_ns = exp_floor_ns(dev, "exp16_nonpos", repeat);
  const double silu_ns = exp_floor_ns(dev, "silu16", repeat);
  std::printf("median of %d interleaved rounds; device copy bandwidth %.1f GB/s (%s)\n", repeat,
              peak.gbps, peak.from_cache ? "cached" : "measured now");
  std::printf(
      "arithmetic floor (kernels/exp_floor.cl, best of %d): exp16_nonpos %.3f ns, silu16 "
      "%.3f ns a value\n",
      repeat, exp_ns, silu_ns);
  std::printf("%-48s %9s %9s %8s %8s %9s %8s%s\n", "kernel(s)", "ms", "GB/s", "of copy", "of peak",
              "floor ms", "reach", o.kernels_b.empty() ? "" : "  B/A time");
  for (const auto& c : cases) {
    const double ms = median(c.ms), gbps = c.bytes / ms * 1e-6;
    std::printf("%-48s %9.3f %9.1f %7.0f%% %7.0f%%", c.what.c_str(), ms, gbps,
                100 * gbps / copy_gbps, peak.gbps > 0 ? 100 * gbps / peak.gbps : 0.0);
    if (c.exps + c.silus > 0) {
      // floor: the exponentials' time alone, all at full vector width (the kernels' float4 and
      // scalar tails cost more: a lower bound); reach: the share of the copy bandwidth a kernel
      // bound by them would have.
      const double floor_ms = (c.exps * exp_ns + c.silus * silu_ns) * 1e-6;
      const double copy_ms = c.bytes / copy_gbps * 1e-6;
      std::printf(" %9.3f %7.0f%%", floor_ms, 100 * std::min(1.0, copy_ms / floor_ms));
    }
    if (c.twin >= 0) {  // the median of the rounds' ratios: each round's twins ran side by side
      std::vector<double> ratio;
      for (size_t r = 0; r < c.ms.size(); ++r) ratio.push_back(c.ms[r] / cases[c.twin].ms[r]);
      std::printf("%*s %9.2f", c.exps + c.silus > 0 ? 0 : 19, "", median(ratio));
    }
    std::printf("\n");
    if (std::getenv("WAFT_BENCH_NODES") && c.g->nodes().size() > 1)  // the last round's nodes
      for (const auto& n : c.g->node_timings())
        std::printf("    %-44s %9.3f\n", n.name.c_str(), n.ms);
  }
  return 0;
}

// x + fc2(GELU(fc1(x))) with constant weights: a graph smoke check with a closed-form answer.
int bench_demo(const std::shared_ptr<Device>& dev, int tokens, int width, int repeat) {
  Graph g(dev);
  std::printf("kernel styles: %s\n", g.tuning().describe().c_str());
  // x + fc2(GELU(fc1(x))): the MLP half of a ViT block with its residual fused.
  const TensorId x = g.input("x", Shape{1, 1, tokens, width});
  const auto fc1 =
      ops::upload_linear(g, "fc1", std::vector<float>(size_t(4) * width * width, 0.01f),
                         std::vector<float>(4 * width, 0.f), 4 * width, width, ops::Act::Gelu);
  const auto fc2 =
      ops::upload_linear(g, "fc2", std::vector<float>(size_t(4) * width * width, 0.01f),
                         std::vector<float>(width, 0.f), width, 4 * width);
  const TensorId h = ops::linear(g, "mlp.fc1", x, fc1);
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
        std::tie(o.tile_rows, o.tile_cols) = two_ints(a, value(), "RxC, e.g. 6x16");
        if (o.tile_rows < 1 || o.tile_rows > 12 || o.tile_cols % 16 != 0 || o.tile_cols < 16 ||
            o.tile_cols > 64)
          throw Error("--gemm-tile: rows 1..12, columns 16, 32, 48 or 64");
      } else if (a == "--attn-block") {
        std::tie(o.attn_queries, o.attn_keys) = two_ints(a, value(), "QxK, e.g. 8x32");
        if (o.attn_keys % 16 != 0 ||
            !ops::valid_attention_cpu_blocking(o.attn_queries, o.attn_keys / 16))
          throw Error(
              std::string("--attn-block QxK: K counts keys, 16 a vector; the CPU kernel takes ") +
              ops::kAttentionCpuBlockingRule);
      } else if (a == "--act") {
        const std::string v = value();
        if (v == "gelu")
          o.act = ops::Act::Gelu;
        else if (v == "silu")
          o.act = ops::Act::Silu;
        else if (v != "none")
          throw Error("--act expects none, gelu or silu");
      } else if (a == "--stride") {
        o.stride = to_int(value());
        if (o.stride != 1 && o.stride != 2) throw Error("--stride expects 1 or 2");
      } else if (a == "--conv-px") {
        std::stringstream list(value());
        for (std::string v; std::getline(list, v, ',');) {
          const int px = to_int(v);
          if (px != 2 && px != 3 && px != 4 && px != 6 && px != 8)
            throw Error("--conv-px: pixels a work-item are 2, 3, 4, 6 or 8, not '" + v + "'");
          o.conv_px.push_back(px);
        }
      } else if (a == "--wino-runs") {
        std::stringstream list(value());
        for (std::string v; std::getline(list, v, ',');) {
          const int n = to_int(v);
          if (n < 1 || n > 16) throw Error("--wino-runs: runs a pass are 1 to 16, not '" + v + "'");
          o.wino_groups.push_back(n);
        }
      } else if (a == "--kernels-b") {
        o.kernels_b = value();
      } else if (a == "--residual") {
        o.residual = true;
      } else if (a == "--in-place") {
        o.in_place = true;
      } else if (a == "--winograd") {
        o.winograd = to_int(value());
        if (!winograd_size_valid(o.winograd))
          throw Error("--winograd expects " + winograd_sizes_text());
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
    if (o.in_place && !o.residual) throw Error("--in-place needs --residual (what it writes over)");
    if (!o.wino_groups.empty() && !o.winograd)
      throw Error("--wino-runs needs --winograd M (the Winograd paths it splits)");
    if (o.stride != 1 && o.winograd)
      throw Error("--winograd takes stride-1 convolutions only (--stride " +
                  std::to_string(o.stride) + " asked)");
    auto dev = Device::open(o.device);
    if (!o.kernels_b.empty()) {
      if (pos[0] != "conv3x3" && pos[0] != "attention" && pos[0] != "gemm" && pos[0] != "memory")
        throw Error("--kernels-b is for gemm, conv3x3, attention and memory");
      if (!std::ifstream(o.kernels_b + "/common.cl"))
        throw Error("--kernels-b " + o.kernels_b +
                    ": not a folder of kernel sources (no common.cl there; copy kernels/)");
      o.device_b = Device::open(o.device);
    }
    std::printf("device: %s | %s | driver %s\n", dev->info().name.c_str(),
                dev->info().platform_name.c_str(), dev->info().driver_version.c_str());
    if (const std::string w = pocl_worker_threads(dev->info()); !w.empty())
      std::printf("PoCL worker threads: %s\n", w.c_str());
    if (pos[0] == "gemm" && pos.size() == 4) {
      bench_gemm(dev, to_int(pos[1]), to_int(pos[2]), to_int(pos[3]), o);
    } else if (pos[0] == "qkv" && pos.size() == 4) {
      bench_qkv(dev, to_int(pos[1]), to_int(pos[2]), to_int(pos[3]), o);
    } else if (pos[0] == "attention" && pos.size() == 4) {
      bench_attention(dev, to_int(pos[1]), to_int(pos[2]), to_int(pos[3]), o);
    } else if (pos[0] == "conv3x3" && pos.size() == 5) {
      bench_conv3x3(dev, to_int(pos[1]), to_int(pos[2]), to_int(pos[3]), to_int(pos[4]), o);
    } else if (pos[0] == "peak" && pos.size() == 1) {
      return bench_peak(dev, o.repeat);
    } else if (pos[0] == "upconv" && pos.size() == 6) {
      bench_upconv(dev, to_int(pos[1]), to_int(pos[2]), to_int(pos[3]), to_int(pos[4]),
                   to_int(pos[5]), o);
    } else if (pos[0] == "memory" && (pos.size() == 1 || pos.size() == 4)) {
      return bench_memory(dev, pos.size() == 4 ? to_int(pos[1]) : 136,
                          pos.size() == 4 ? to_int(pos[2]) : 240,
                          pos.size() == 4 ? to_int(pos[3]) : 48, std::max(o.repeat, 9), o);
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
