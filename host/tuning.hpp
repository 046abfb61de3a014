// Per-device kernel variants and their compile-time parameters, chosen once per device (CPU-style
// kernels for PoCL and other CPU drivers, local-memory tiles for GPUs). The benchmark prints the
// table; WAFT_GEMM=cpu|tiled overrides the GEMM variant (the tests run both on PoCL).
//
// Parameters that depend on the shape as well (the CPU GEMM micro-tile) are measured on the
// device by the families' tuners (host/ops/gemm.cpp) and kept in the device's TuningDb
// (host/tuning_db.hpp); what is here is the heuristic those tuners start from and fall back to
// (WAFT_TUNE=off).
#pragma once

#include <string>
#include <vector>

namespace waft {

struct DeviceInfo;

enum class KernelStyle { CPU, Tiled };

// CPU GEMM micro-tile: rows x 16*col_vectors columns per work-item (kernels/gemm.cl RM, CB).
struct GemmTile {
  int rows = 0, col_vectors = 0;
  bool valid() const { return rows >= 1 && rows <= 12 && col_vectors >= 1 && col_vectors <= 4; }
  std::string str() const;  // "8x32"
  bool operator==(const GemmTile& o) const {
    return rows == o.rows && col_vectors == o.col_vectors;
  }
};

// The transform sizes m of kernels/winograd.cl's F(m x m, 3x3): the one list of them (the
// WAFT_WINOGRAD setting, the ops' support checks, the stored choice and waft-bench-ops use it).
inline constexpr int kWinogradSizes[] = {2, 4, 6};
// The attention tuner's one key (its measured shape: heads of 64, host/ops/attention.cpp).
inline constexpr const char* kAttentionTuneKey = "cpu d=64";
bool winograd_size_valid(int m);
// The list as words for messages: "2, 4 or 6".
std::string winograd_sizes_text();

struct Tuning {
  // GEMM, 1x1 convolutions and everything built on the same micro-kernel.
  KernelStyle gemm = KernelStyle::CPU;
  // CPU GEMM micro-tile forced for every shape (tests and benchmarks set it); 0 x 0: chosen per
  // shape (tuned, else gemm_cpu_heuristic).
  int gemm_cpu_rows = 0, gemm_cpu_col_vectors = 0;
  // CPU GEMM: the rows in chunks whose A takes about this many bytes, each chunk finished by
  // every column panel before the next begins, so that a core's rows of A stay in its L2 while
  // the panels of B stream past (without chunks every group of column panels rereads all of A
  // from the last-level cache). 0: no chunks. Tuning::for_device sets half the host's L2 (the
  // size sysconf reports for one L2, a core's on the CPUs measured) for CPU devices, whose
  // driver runs on the host, when the host reports it; GPUs and other devices get none.
  size_t gemm_row_chunk_bytes = 0;
  // CL_DEVICE_NATIVE_VECTOR_WIDTH_FLOAT: 16 with AVX-512 (32 registers), 8 with AVX2 (16).
  int native_float_width = 16;
  // Tiled (GPU) GEMM: a work-group computes TM x TN of C, each work-item WM x WN, K step TK.
  int gemm_tm = 64, gemm_tn = 64, gemm_tk = 16, gemm_wm = 4, gemm_wn = 4;
  // Direct/implicit-GEMM convolutions follow the GEMM style.
  KernelStyle conv = KernelStyle::CPU;
  // CPU conv2d and conv_transpose: output pixels per work-item for 1, 2 and 3 float16 vectors of
  // output channels (ops::conv2d_vectors; 2, 3, 4, 6 or 8), sized so the accumulators stay in
  // registers where they can (Tuning::for_device); the heuristic of the device's tuned choice.
  // Two vectors take 6 pixels (12 accumulators of 32 registers): 4 lost to 6 and 8 by 7-22 % on
  // the network's stride-2 convolutions (Zen 5, `waft-bench-ops conv3x3 ... --stride 2
  // --conv-px 4,6,8`), and with 4 as the heuristic the race was {4, 3, 6}, which a noisy host
  // could settle on 4. Three vectors keep 4, so their race is {4, 3, 6}: there 8 lost (0.93x)
  // and its program is the costliest of the candidates to build (3.3-3.5 s on first use,
  // against 1.0 s for 3 pixels), while the tuner chose 6 in five of six runs (3 once); as the
  // heuristic, 6 measured within 1 % of 4 alone (bench/RESULTS.md, twenty-seventh session).
  int conv_cpu_pixels[3] = {8, 6, 4};
  // Use conv_cpu_pixels as they are (tests and benchmarks set them) instead of the device's
  // tuned choice (ops::conv_cpu_pixels_choice), of which they are the heuristic.
  bool conv_cpu_pixels_forced = false;
  // Stride-1 3x3 convolutions (pad 1) through Winograd F(m x m, 3x3): 0 = direct, else m (2, 4
  // or 6). Chosen per device and shape class by the tuner, as direct vs Winograd is a matter of
  // each CPU's memory bandwidth against its FMA throughput, and F(4x4) vs F(6x6) of its caches
  // against the layer's transformed weights.
  // -1: chosen per device and class (ops::conv3x3_winograd_choice, ops::conv3x3_winograd_key:
  // measured direct vs Winograd).
  int conv_winograd = -1;
  // Winograd: runs of tiles that share one pass over the transformed weights U (kernels/
  // winograd.cl's RG), as many as have their scratch within winograd_group_bytes (ops::
  // winograd_run_group). Tuning::for_device sets half the host's L2 for CPU devices, as for
  // gemm_row_chunk_bytes; 0: one run a pass. winograd_run_group forces a count (tests,
  // benchmarks); 0: that rule.
  size_t winograd_group_bytes = 0;
  int winograd_run_group = 0;
  // Attention: queries per work-group (tiled) and key block length.
  KernelStyle attention = KernelStyle::CPU;
  int attn_block_q = 32, attn_block_k = 32;
  // CPU attention (kernels/attention.cl QB, KV): queries per sub-block (a work-item takes 24)
  // and key/channel vectors per step; forced when both are set, else tuned per device (0 x 0).
  int attn_cpu_queries = 0, attn_cpu_key_vectors = 0;

  static Tuning for_device(const DeviceInfo& info);
  std::string describe() const;

  // The forced tile when set.
  GemmTile gemm_cpu_forced() const { return {gemm_cpu_rows, gemm_cpu_col_vectors}; }
  // The register-file heuristic for n output columns: the column-vector count with the least
  // padding of n (ties to 2 vectors), then as many rows as keep accumulators in registers.
  GemmTile gemm_cpu_heuristic(int n) const;
  // Every tile the GEMM tuner may pick on this device (each is covered by tests/test_gemm.cpp).
  std::vector<GemmTile> gemm_cpu_candidates() const;
  // The CPU convolutions' pixel blockings for `vectors` float16s of channels that keep the
  // accumulators in registers: the heuristic (conv_cpu_pixels) first, then the sizes next to it
  // among 2, 3, 4, 6 and 8 (at most three): the tuner's candidates
  // (each is covered by tests/test_conv2d.cpp and tests/test_conv_transpose.cpp).
  std::vector<int> conv_cpu_pixel_candidates(int vectors) const;
  // The same for the CPU attention's (queries, key vectors): heuristic and tuner candidates.
  std::pair<int, int> attn_cpu_heuristic() const;
  std::vector<std::pair<int, int>> attn_cpu_candidates() const;
  // The heuristic a tuner measures its candidates against, as its entries name it ("6x16" for
  // ("gemm", "n=1152 k=384") on AVX2, "6 px x 16" for ("conv2d", "cpu nv=1"), "direct" for
  // "winograd"), "" for a family or key no tuner here stores. An entry measured against another
  // is measured again (TuningDb::find).
  std::string heuristic_name(const std::string& family, const std::string& key) const;
};

// WAFT_TUNE: "off" (heuristics only, no measuring and no stored choices), "on" (default: stored
// choices, measuring on first use), "force" (measure again, replacing stored choices).
enum class TuneMode { Off, On, Force };
// A candidate replaces the heuristic only when it measured at least 5 % faster: the tuners time
// kernels alone, with their operands hot in the caches, and smaller differences did not carry
// over to the whole network (2026-12-15: attention 4x32 measured 3 % faster alone, and was 28 %
// slower in DAv2S-4 at 544x960).
constexpr double kTuneMargin = 0.95;
TuneMode tune_mode();
// WAFT_TUNE_BUDGET: the seconds one process may spend measuring choices on first use of a
// device (per device object: TuningDb), candidates' program builds included (default
// kTuneBudgetSeconds; 0: nothing measured, stored choices only; "none": no bound, as
// `waft-stereo tune` sets). The shapes left when it is spent keep the heuristics in that process
// and are measured by a later one. Returns < 0 for no bound.
constexpr double kTuneBudgetSeconds = 60;
double tune_budget_seconds();

const char* style_name(KernelStyle s);

// Why the tiled GEMM-style kernels (gemm_tiled, conv2d_tiled, conv_transpose_tiled) with t's
// TM/TN/TK/WM/WN cannot run on `info`: the (TN/WN) x (TM/WM) work-group against the device's
// work-group and work-item limits, the TK x (TM + 1 + TN) floats of local memory against its
// local memory; "" when they fit.
std::string tiled_gemm_misfit(const Tuning& t, const DeviceInfo& info);
// The same for attention_tiled: BQ x 1 x 1 work-groups, 2 x BK x 64 floats of local memory.
std::string tiled_attention_misfit(const Tuning& t, const DeviceInfo& info);

}  // namespace waft
