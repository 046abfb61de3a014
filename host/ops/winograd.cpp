#include "host/ops/winograd.hpp"

#include <algorithm>

#include "host/parallel.hpp"
#include "host/program_cache.hpp"

namespace waft::ops {

namespace {

// Scratch (V and M of the runs of tiles of one pass over U) a work-item may use, at most the
// device's local memory (PoCL: 512 KiB). Each pass reads all of U, so fewer tiles a run cost U
// traffic where U is large: 384 -> 384 channels at 34x60 ran 17.1 ms with 8 tiles a run (497
// KiB) against 19.8 ms with 4 (a 256 KiB budget); 48 channels need 110 KiB a run of 6 tiles.
constexpr size_t kScratchBudget = 512 * 1024;

int c16(int cin) {
  return static_cast<int>(round_up(cin, 16));
}

// The CPU micro-kernel's shape: tiles (GEMM rows) per run and float16 vectors of output channels,
// as gemm_cpu's: AVX-512 (32 registers) 8 rows x up to 3 vectors (24 accumulators + 3 weight
// vectors + 1 broadcast); AVX2 (16 registers, a float16 is two) 6 rows x 1 vector. The vectors
// follow the CPU-style convolutions' rule (cpu_conv_vectors) whatever style the direct ones
// take: the Winograd kernel is CPU-style only (tests run it on GPU-style devices too, Oclgrind's
// small local memory among them).
int winograd_vectors(const Tuning& t, int cout) {
  return cpu_conv_vectors(t.native_float_width, cout);
}
int winograd_max_rows(const Tuning& t) {
  return t.native_float_width >= 16 ? 8 : 6;
}

size_t scratch_bytes(int alpha2, int cin, int rows, int cn) {
  return sizeof(float) * alpha2 * rows * (size_t(c16(cin)) + cn);
}

size_t scratch_budget(Graph& g) {
  const uint64_t local = g.device().info().local_mem_bytes;
  return local ? std::min<size_t>(kScratchBudget, local) : kScratchBudget;
}

}  // namespace

// G of F(m x m, 3x3) (alpha x 3), from the Toom-Cook construction on the points of
// kernels/winograd.cl's B^T and A^T: row j of a finite point p_j is (1, p_j, p_j^2) /
// prod_{l != j} (p_j - p_l), the last (infinity) (0, 0, 1). F(2) and F(4) as in Lavin & Gray.
std::vector<double> winograd_g(int m) {
  if (m == 2) return {1, 0, 0, 0.5, 0.5, 0.5, 0.5, -0.5, 0.5, 0, 0, 1};
  // clang-format off
  if (m == 6)  // points 0, 1, -1, 2, -2, 1/2, -1/2 (row 0's sign moved into B^T's)
    return {1,           0,            0,
            -2.0 / 9,    -2.0 / 9,     -2.0 / 9,
            -2.0 / 9,    2.0 / 9,      -2.0 / 9,
            1.0 / 90,    1.0 / 45,     2.0 / 45,
            1.0 / 90,    -1.0 / 45,    2.0 / 45,
            32.0 / 45,   16.0 / 45,    8.0 / 45,
            32.0 / 45,   -16.0 / 45,   8.0 / 45,
            0,           0,            1};
  return {1.0 / 4,  0,         0,
          -1.0 / 6, -1.0 / 6,  -1.0 / 6,
          -1.0 / 6, 1.0 / 6,   -1.0 / 6,
          1.0 / 24, 1.0 / 12,  1.0 / 6,
          1.0 / 24, -1.0 / 12, 1.0 / 6,
          0,        0,         1};
  // clang-format on
}

int winograd_run_tiles(int tiles_x, int max_rows) {
  // A run always computes its RM tiles (the GEMM rows past the row's end are thrown away), so a
  // row of tiles that is not a multiple of RM pays for the difference: the network's rows at
  // F(6x6) are multiples of 5 (480 / 6 = 80, 40, 20, 10, 5), 4 of every 84 tiles lost at RM = 6
  // and 4 of 24 at 120 columns. Runs down to three quarters of the limit are considered, the
  // fewest tiles computed winning (ties: the longer run). No shorter: each run reads all of U
  // again (kScratchBudget's figures), and the limit may already be the scratch budget's.
  int best = max_rows;
  for (int r = max_rows - 1; r >= std::max(1, (3 * max_rows + 3) / 4); --r)
    if (ceil_div(tiles_x, r) * r < ceil_div(tiles_x, best) * best) best = r;
  return best;
}

int winograd_run_group(const Tuning& t, size_t run_scratch, size_t budget, int runs, int total_runs,
                       int compute_units) {
  // Each run's GEMM reads all of U, (cout / CN) x alpha2 slices of C16 x CN floats; grouped,
  // a slice is read from memory once for the group and from L1 for the others. U outgrows L2
  // at F(6x6) already for 48 -> 48 channels (590 KiB, Zen 3: 512 KiB), and groups whose V and M
  // stay within half the L2 keep them there. Zen 3, 48 -> 48 at F(6x6), runs of 5 tiles (80 KiB
  // of scratch each), RG = 3 against 1, interleaved in one process (`waft-bench-ops conv3x3
  // --wino-runs 1,3,1,3`): 272x480 3-5 % faster (each work-item's 4 runs in a group of 3 and one
  // of 1), 136x240 3-12 % (3 runs, or 2, in one group), 68x120 4-11 % (groups of 2); RG = 4
  // (320 KiB) was slower than 3 at each (bench/RESULTS.md, 2026-12-24).
  // The launcher gives each work-item at least a group, so the rule's groups shrink where they
  // would leave fewer than 4 work-items a compute unit (34x60 on 2 cores: one run a pass).
  size_t rg = t.winograd_run_group > 0 ? size_t(t.winograd_run_group) : 1;
  if (t.winograd_run_group <= 0 && run_scratch > 0) {
    rg = std::max<size_t>(1, t.winograd_group_bytes / run_scratch);
    rg = std::min<size_t>(rg, std::max(1, total_runs / (4 * std::max(compute_units, 1))));
  }
  if (run_scratch > 0) rg = std::min(rg, std::max<size_t>(1, budget / run_scratch));
  return int(std::clamp<size_t>(rg, 1, size_t(std::max(runs, 1))));
}

int winograd_alpha2(int m) {
  if (!winograd_size_valid(m))
    throw Error("winograd: F(m x m, 3x3) needs m = " + winograd_sizes_text() + ", got " +
                std::to_string(m));
  return (m + 2) * (m + 2);
}

bool winograd_supported(Graph& g, int cin, int m) {
  const Tuning& t = g.tuning();
  if (t.conv != KernelStyle::CPU || !winograd_size_valid(m) || cin < 1) return false;
  return scratch_bytes(winograd_alpha2(m), cin, 1, 16 * 3) <= scratch_budget(g);
}

std::vector<float> winograd_transform_weight(const std::vector<float>& w, int cout, int cin, int m,
                                             int nv) {
  const int a2 = winograd_alpha2(m), alpha = m + 2;
  if (w.size() != size_t(cout) * cin * 9 || nv < 1 || nv > 3)
    throw Error("winograd_transform_weight: " + std::to_string(w.size()) + " values for [" +
                std::to_string(cout) + ", " + std::to_string(cin) + ", 3, 3]");
  const std::vector<double> G = winograd_g(m);
  const size_t cn = 16 * nv, k16 = c16(cin), blocks = ceil_div(cout, int(cn));
  std::vector<float> u(blocks * a2 * k16 * cn, 0.f);
  // Per (block of cn outputs, input channel): the block's cn kernels side by side, so that every
  // step below is a loop over contiguous outputs (vectorised) and U is written in its own order.
  // (Output by output, the scattered writes and scalar double steps made this transform most of
  // a graph build: DAv2S-4 at 544x960 with F(6x6), 723 ms against 138 ms without Winograd.) The
  // arithmetic and its order per value are as before: t = G g, then U = t G^T, in double.
  // (block, input channel) pairs write disjoint parts of U: spread over threads.
  parallel_for(int(blocks) * cin, [&](int pair) {
    const size_t blk = size_t(pair / cin);
    const int ci = pair % cin;
    const int o0 = int(blk * cn), no = std::min(int(cn), cout - o0);
    std::vector<double> gb(9 * cn, 0.0), t(size_t(alpha) * 3 * cn);
    for (int o = 0; o < no; ++o) {
      const float* g = &w[(size_t(o0 + o) * cin + ci) * 9];
      for (int k = 0; k < 9; ++k) gb[k * cn + o] = g[k];
    }
    // t[i][kx][o] = sum_ky G[i][ky] g[ky][kx][o]
    for (int i = 0; i < alpha; ++i)
      for (int kx = 0; kx < 3; ++kx) {
        double* ti = &t[(size_t(i) * 3 + kx) * cn];
        const double g0 = G[i * 3], g1 = G[i * 3 + 1], g2 = G[i * 3 + 2];
        const double *r0 = &gb[kx * cn], *r1 = &gb[(3 + kx) * cn], *r2 = &gb[(6 + kx) * cn];
        for (size_t o = 0; o < cn; ++o) ti[o] = ((0.0 + g0 * r0[o]) + g1 * r1[o]) + g2 * r2[o];
      }
    // U[i][j][o] = sum_kx t[i][kx][o] G[j][kx]
    for (int i = 0; i < alpha; ++i)
      for (int j = 0; j < alpha; ++j) {
        const double h0 = G[j * 3], h1 = G[j * 3 + 1], h2 = G[j * 3 + 2];
        const double* t0 = &t[(size_t(i) * 3) * cn];
        const double *t1 = t0 + cn, *t2 = t0 + 2 * cn;
        float* dst = &u[((blk * a2 + size_t(i) * alpha + j) * k16 + ci) * cn];
        for (size_t o = 0; o < cn; ++o)
          dst[o] = static_cast<float>(((0.0 + t0[o] * h0) + t1[o] * h1) + t2[o] * h2);
      }
  });
  return u;
}

TensorId upload_winograd_weight(Graph& g, const std::string& name, const std::vector<float>& w,
                                int cout, int cin, int m) {
  const int nv = winograd_vectors(g.tuning(), cout), cn = 16 * nv;
  // Float whatever the storage (kernels/winograd.cl: U's entries go below half's normal range).
  // Transformed only when the graph's constant pool lacks it (a model's later graphs).
  return g.constant(
      name + ".winograd" + std::to_string(m),
      Shape{ceil_div(cout, cn), winograd_alpha2(m), c16(cin), cn},
      [&] { return winograd_transform_weight(w, cout, cin, m, nv); }, DType::F32);
}

void winograd_conv3x3_into(Graph& g, const std::string& name, TensorId x, int x_offset,
                           const Conv2dWeights& w, TensorId out, int out_offset,
                           const ConvEpilogue& e) {
  const Shape xs = g.shape(x), os = g.shape(out);
  const int Cin = w.cin, Cout = w.cout;
  require(w.k == 3 && w.winograd != kNoTensor, "winograd", name,
          "needs 3x3 weights uploaded with their Winograd transform");
  require(x != out, "winograd", name, "input and output are the same tensor");
  require(x_offset >= 0 && x_offset + Cin <= xs.c, "winograd", name,
          "input channels [" + std::to_string(x_offset) + ", " + std::to_string(x_offset + Cin) +
              ") exceed " + xs.str());
  require(os.n == xs.n && os.h == xs.h && os.w == xs.w, "winograd", name,
          "output " + os.str() + " should have the input's size " + xs.str());
  require(out_offset >= 0 && out_offset + Cout <= os.c, "winograd", name,
          "output channels [" + std::to_string(out_offset) + ", " +
              std::to_string(out_offset + Cout) + ") exceed " + os.str());
  const Shape us = g.shape(w.winograd);
  const int a2 = us.h, cn = us.c, nv = cn / 16;
  const int m = a2 == 64 ? 6 : a2 == 36 ? 4 : a2 == 16 ? 2 : 0;
  require(m != 0 && cn % 16 == 0 && nv >= 1 && nv <= 3 && us.w == c16(Cin) &&
              us.n == ceil_div(Cout, cn),
          "winograd", name,
          "transformed weight " + us.str() + " is not packed for cin=" + std::to_string(Cin) +
              ", cout=" + std::to_string(Cout));
  int ldr = 0;
  if (e.residual != kNoTensor) {
    const Shape rs = g.shape(e.residual);
    require(rs.n == os.n && rs.h == os.h && rs.w == os.w && e.residual_offset >= 0 &&
                e.residual_offset + Cout <= rs.c,
            "winograd", name,
            "residual " + rs.str() + " (offset " + std::to_string(e.residual_offset) +
                ") does not match the output " + os.str());
    require(e.residual != x, "winograd", name, "the residual may not be the input");
    ldr = rs.c;
  }
  const size_t budget = scratch_budget(g);
  int rm = winograd_max_rows(g.tuning());
  while (rm > 1 && scratch_bytes(a2, Cin, rm, cn) > budget) --rm;
  require(scratch_bytes(a2, Cin, rm, cn) <= budget, "winograd", name,
          std::to_string(Cin) + " input channels need more scratch than the local memory has");
  const int tiles_x = ceil_div(xs.w, m), tiles_y = ceil_div(xs.h, m);
  rm = winograd_run_tiles(tiles_x, rm);
  const int runs = ceil_div(tiles_x, rm);
  const size_t run_scratch = scratch_bytes(a2, Cin, rm, cn);
  const int total_runs = runs * tiles_y * xs.n;
  const int rg = winograd_run_group(g.tuning(), run_scratch, budget, runs, total_runs,
                                    int(g.device().info().compute_units));
  // Work-groups of one work-item (their scratch is private and stays cached), each taking
  // several runs of a tile row so that PoCL's per-group cost is spread: about 128 work-items
  // in all (fewer where a group of runs each makes fewer), the runs of a row split evenly
  // between its work-items. A work-item takes its runs RG at a time, the last group with
  // what is left (e.g. 4 runs with RG = 3: a group of 3, then 1).
  const int per_item = std::clamp(std::max(total_runs / 128, rg), 1, runs);
  const int items_x = ceil_div(runs, per_item);
  const int bpw = ceil_div(runs, items_x);

  NodeDesc node;
  node.name = name;
  node.family = "winograd";
  node.kernel = "winograd_cpu";
  // The prefetch option (PoCL's CPU devices): each tile asks for the next one's input and output
  // lines (kernels/winograd.cl).
  node.options = epilogue_options(act_bit(e.act)) + " -DNV=" + std::to_string(nv) +
                 " -DRM=" + std::to_string(rm) + " -DWM=" + std::to_string(m) +
                 prefetch_option(g.device().info());
  const TensorId dummy = x;  // a valid buffer for operands the variant never reads
  const bool in_place = e.residual == out;
  const int epi = epilogue_flags(w.bias != kNoTensor, false, e.residual != kNoTensor, e.act);
  node.args = {Arg::integer(xs.n),
               Arg::integer(xs.h),
               Arg::integer(xs.w),
               Arg::integer(Cin),
               Arg::integer(Cout),
               Arg::integer(tiles_x),
               Arg::integer(bpw),
               Arg::in(x),
               Arg::integer(x_offset),
               Arg::integer(xs.c),
               Arg::in_f32(w.winograd),
               Arg::in(w.bias != kNoTensor ? w.bias : dummy),
               Arg::in(e.residual != kNoTensor ? e.residual : dummy),
               Arg::integer(e.residual_offset),
               Arg::integer(ldr),
               in_place ? Arg::inout(out) : Arg::out(out),
               Arg::integer(out_offset),
               Arg::integer(os.c),
               Arg::integer(rg),
               Arg::integer(epi),
               Arg::local(rg * run_scratch)};
  node.variant = "epi=" + std::to_string(epi) + " rg=" + std::to_string(rg);
  allow_residual_in_place(g, node, e.residual, e.residual_offset, out, out_offset);
  node.local = {1, 1, 1};
  node.global = {size_t(items_x), size_t(tiles_y), size_t(xs.n)};
  // Counted as the direct convolution's arithmetic, so that GFLOP/s compare with conv2d's.
  const size_t M = xs.pixels();
  node.flops = 2.0 * M * Cout * Cin * 9;
  node.fused_ops = (w.bias != kNoTensor) + (e.act != Act::None) + (e.residual != kNoTensor);
  node.fused_bytes = node.fused_ops * 2.0 * M * Cout * g.storage_bytes();
  g.add_node(std::move(node));
}

}  // namespace waft::ops
