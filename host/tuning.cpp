#include "host/tuning.hpp"

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <iterator>
#include <sstream>

#include "host/device.hpp"

namespace waft {

const char* style_name(KernelStyle s) {
  return s == KernelStyle::CPU ? "cpu" : "tiled";
}

namespace {

void env_style(const char* var, KernelStyle& s) {
  const char* v = std::getenv(var);
  if (!v || !*v) return;
  const std::string x(v);
  if (x == "cpu")
    s = KernelStyle::CPU;
  else if (x == "tiled")
    s = KernelStyle::Tiled;
  else
    throw Error(std::string(var) + "='" + x + "': expected 'cpu' or 'tiled'");
}

// The size of one of the host's L2 caches (sysconf), 0 when it does not say. DAv2S-4 at 544x960 on
// 2 Zen 3 cores (512 KiB L2), chunks of 256 KiB of A against none, 10 alternating rounds: the GEMM
// family's time relative to the attention's (the load of the moment) 2 % lower in 8 of them;
// the encoder's 4082 x 1536 x 384 alone 25.1-25.5 ms in 6 rounds where without chunks 2 of 6
// took 30.8 (bench/RESULTS.md, 2026-12-22).
size_t host_l2_bytes() {
#ifdef _SC_LEVEL2_CACHE_SIZE
  const long l2 = sysconf(_SC_LEVEL2_CACHE_SIZE);
  return l2 > 0 ? size_t(l2) : 0;
#else
  return 0;
#endif
}

}  // namespace

Tuning Tuning::for_device(const DeviceInfo& info) {
  Tuning t;
  const bool cpu = info.device_class == DeviceClass::CPU || !info.local_mem_is_dedicated;
  t.gemm = t.conv = t.attention = cpu ? KernelStyle::CPU : KernelStyle::Tiled;
  t.native_float_width = static_cast<int>(info.native_float_width);
  if (info.device_class == DeviceClass::CPU)
    t.gemm_row_chunk_bytes = t.winograd_group_bytes = host_l2_bytes() / 2;
  if (cpu && info.native_float_width < 16) {
    // 16 registers, a float16 is two: the convolutions take one vector of channels
    // (ops::conv2d_vectors) x 6 pixels, 12 accumulator registers as the GEMM's 6 x 16. The
    // others serve Tunings that force the wide rule (tests): 2 vectors x 2 pixels fit; 3 vectors
    // spill at any count, least at 2 (4 were 8-10 % slower on 136x240x48 -> 48, RESULTS.md).
    t.conv_cpu_pixels[0] = 6;
    t.conv_cpu_pixels[1] = 2;
    t.conv_cpu_pixels[2] = 2;
  }
  if (!cpu) {
    // Tiles from the device's reported limits. GEMM and convolutions: 64x64 with 4x4 per
    // work-item (256 work-items, 8.2 KiB of local memory), else 32x32 (64, 4.2 KiB), else 16x16
    // (16, 2.1 KiB). Attention from BQ=32, BK=32 (32 work-items, 16 KiB): BQ halved to the
    // work-group limits, BK to the local memory, neither below 8. A device that takes none of
    // them gets the CPU-style kernels, which need neither local memory nor large work-groups.
    for (int tile : {64, 32, 16}) {
      t.gemm_tm = t.gemm_tn = tile;
      if (tiled_gemm_misfit(t, info).empty()) break;
    }
    if (!tiled_gemm_misfit(t, info).empty()) t.gemm = t.conv = KernelStyle::CPU;
    const size_t max_bq = std::min(info.max_work_group_size, info.max_work_item_sizes[0]);
    while (size_t(t.attn_block_q) > max_bq && t.attn_block_q > 8) t.attn_block_q /= 2;
    while (!tiled_attention_misfit(t, info).empty() && t.attn_block_k > 8) t.attn_block_k /= 2;
    if (!tiled_attention_misfit(t, info).empty()) t.attention = KernelStyle::CPU;
  }
  env_style("WAFT_GEMM", t.gemm);
  env_style("WAFT_CONV", t.conv);
  env_style("WAFT_ATTENTION", t.attention);
  // WAFT_WINOGRAD=0|2|4|6: stride-1 3x3 convolutions direct or through F(m x m, 3x3).
  if (const char* v = std::getenv("WAFT_WINOGRAD"); v && *v) {
    const std::string x(v);
    if (x.size() != 1 || (x != "0" && !winograd_size_valid(x[0] - '0')))
      throw Error("WAFT_WINOGRAD='" + x + "': expected 0 (direct), " + winograd_sizes_text());
    t.conv_winograd = x[0] - '0';
  }
  return t;
}

bool winograd_size_valid(int m) {
  for (int v : kWinogradSizes)
    if (v == m) return true;
  return false;
}

std::string winograd_sizes_text() {
  std::string s;
  const size_t n = std::size(kWinogradSizes);
  for (size_t i = 0; i < n; ++i)
    s += (i == 0 ? "" : i + 1 == n ? " or " : ", ") + std::to_string(kWinogradSizes[i]);
  return s;
}

std::string GemmTile::str() const {
  return std::to_string(rows) + "x" + std::to_string(16 * col_vectors);
}

GemmTile Tuning::gemm_cpu_heuristic(int n) const {
  const bool wide = native_float_width >= 16;
  // AVX2: a float16 is two of the 16 ymm registers, so one vector per row and 6 rows (12
  // accumulator registers; bench/RESULTS.md 2026-12-13). AVX-512: 32 zmm registers.
  if (!wide) return {6, 1};
  int best_cv = 2;
  long best_pad = -1;
  for (int cv : {2, 3, 4, 1}) {
    const long pad = (n + 16L * cv - 1) / (16L * cv) * 16L * cv - n;
    if (best_pad < 0 || pad < best_pad) {
      best_pad = pad;
      best_cv = cv;
    }
  }
  // rows * cv accumulators + cv weight vectors + 1 broadcast <= 32.
  static const int rows_for_cv[5] = {0, 12, 8, 8, 6};
  return {rows_for_cv[best_cv], best_cv};
}

std::vector<GemmTile> Tuning::gemm_cpu_candidates() const {
  // AVX-512: the tiles that won a shape on the Xeon (2026-12-15) and the Zen 5 (2026-12-24, its
  // table and two first uses before it). 4 x 32, 4 x 64, 12 x 16 and 8 x 16 never did, and each
  // candidate costs a program build and a compile (about 1.5 s there) per shape class on first
  // use, where the tuning has a budget (kTuneBudgetSeconds).
  if (native_float_width >= 16) return {{8, 2}, {12, 2}, {6, 2}, {8, 3}, {6, 3}, {4, 3}, {6, 4}};
  // 1 x 48: one row of A streamed in order, each broadcast feeding six FMAs. Only 6
  // accumulators (the FMA latency times its pipes wants 8), yet for the pixel-sized GEMMs with
  // 48 columns, whose A (tens of MB) streams once from memory, it beat 6 x 16 by a third on Zen 3
  // (32640 x 48 x 144: 4.6 against 7.1 ms, bench/RESULTS.md 2026-12-24).
  return {{6, 1}, {4, 1}, {5, 1}, {3, 2}, {2, 2}, {1, 3}};
}

std::vector<int> Tuning::conv_cpu_pixel_candidates(int vectors) const {
  const int v = std::clamp(vectors, 1, 3);
  // Registers a float16 takes, and the register file: px * v accumulators, v weight vectors and
  // one broadcast must fit.
  const int regs = native_float_width >= 16 ? 1 : 2, file = native_float_width >= 16 ? 32 : 16;
  const auto fits = [&](int px) { return (px * v + v) * regs + 1 <= file; };
  // The heuristic and its neighbours among the sizes the kernel takes: the direct convolution is
  // some 3 % of the network's time, and each candidate is a program to build on first use (1 to
  // 4 s on PoCL), so all five sizes that fit cost more than they could win. The committed
  // tables' choices (kernels/tuning/: AVX2 EPYC, Zen 5) are the heuristic or the size next to it.
  const std::vector<int> sizes{2, 3, 4, 6, 8};
  const int h = conv_cpu_pixels[v - 1];
  std::vector<int> c{h};
  const auto at = std::find(sizes.begin(), sizes.end(), h);
  if (at != sizes.end()) {
    if (at != sizes.begin() && fits(*(at - 1))) c.push_back(*(at - 1));
    if (at + 1 != sizes.end() && fits(*(at + 1))) c.push_back(*(at + 1));
  }
  return c;
}

std::pair<int, int> Tuning::attn_cpu_heuristic() const {
  // 8 queries x 32 keys: 16 accumulators + 2 key vectors, as the GEMM's 8 x 32 (AVX-512). On
  // AVX2 6 x 16, as the GEMM's 6 x 16: 12 accumulators of the 16 ymm registers and fewer loads
  // per FMA, where 4 x 16's 8 accumulators only just cover the FMA latency times its pipes
  // (Zen 3: 4 cycles x 2); 8 x 16 spills (Zen 3: 98 against 155-161 GFLOP/s). Zen 3,
  // bench/RESULTS.md 2026-12-23: the attention family 2.9-4.9 % faster than at 4 x 16 in 3
  // paired rounds in the network at 544x960, about 3 % alone; earlier sessions had 6 x 16 ahead
  // by about 2 %, too close to call. Below the attention tuner's 10 % margin, so the heuristic
  // is what decides it there.
  return native_float_width >= 16 ? std::pair<int, int>{8, 2} : std::pair<int, int>{6, 1};
}

std::string Tuning::heuristic_name(const std::string& family, const std::string& key) const {
  int a = 0, b = 0;
  if (family == "gemm" && std::sscanf(key.c_str(), "n=%d k=%d", &a, &b) == 2)
    return gemm_cpu_heuristic(a).str();
  if (family == "attention" && key == kAttentionTuneKey)
    return GemmTile{attn_cpu_heuristic().first, attn_cpu_heuristic().second}.str();
  if (family == "conv2d" && std::sscanf(key.c_str(), "cpu nv=%d", &a) == 1 && a >= 1 && a <= 3)
    return std::to_string(conv_cpu_pixel_candidates(a).at(0)) + " px x " + std::to_string(16 * a);
  if (family == "winograd") return "direct";
  return std::string();
}

std::vector<std::pair<int, int>> Tuning::attn_cpu_candidates() const {
  if (native_float_width >= 16) return {{8, 2}, {12, 2}, {8, 1}, {4, 2}, {4, 1}};
  // 6 x 16: 12 of the 16 ymm registers for accumulators, as the GEMM's 6 x 16.
  return {{4, 1}, {6, 1}, {8, 1}, {4, 2}};
}

TuneMode tune_mode() {
  const char* v = std::getenv("WAFT_TUNE");
  if (!v || !*v) return TuneMode::On;
  const std::string x(v);
  if (x == "off" || x == "0") return TuneMode::Off;
  if (x == "on" || x == "1") return TuneMode::On;
  if (x == "force") return TuneMode::Force;
  throw Error("WAFT_TUNE='" + x + "': expected 'off', 'on' or 'force'");
}

double tune_budget_seconds() {
  const char* v = std::getenv("WAFT_TUNE_BUDGET");
  if (!v || !*v) return kTuneBudgetSeconds;
  const std::string x(v);
  if (x == "none") return -1;
  char* end = nullptr;
  const double s = std::strtod(v, &end);
  if (end == v || *end != '\0' || !(s >= 0) || s > 1e9)
    throw Error("WAFT_TUNE_BUDGET='" + x + "': expected seconds (a number, 0 or more) or 'none'");
  return s;
}

namespace {

// "" when a work-group of lx x ly x lz work-items and `local_bytes` of local memory fit `info`.
std::string group_misfit(const DeviceInfo& info, size_t lx, size_t ly, size_t lz,
                         size_t local_bytes) {
  std::ostringstream s;
  const size_t items = lx * ly * lz;
  if (items > info.max_work_group_size)
    s << lx << "x" << ly << "x" << lz << " = " << items << " work-items a group, the device allows "
      << info.max_work_group_size;
  else if (lx > info.max_work_item_sizes[0] || ly > info.max_work_item_sizes[1] ||
           lz > info.max_work_item_sizes[2])
    s << "a " << lx << "x" << ly << "x" << lz << " work-group, the device allows at most "
      << info.max_work_item_sizes[0] << "x" << info.max_work_item_sizes[1] << "x"
      << info.max_work_item_sizes[2];
  else if (local_bytes > info.local_mem_bytes)
    s << local_bytes << " bytes of local memory, the device has " << info.local_mem_bytes;
  return s.str();
}

}  // namespace

std::string tiled_gemm_misfit(const Tuning& t, const DeviceInfo& info) {
  if (t.gemm_wm < 1 || t.gemm_wn < 1 || t.gemm_tm % t.gemm_wm || t.gemm_tn % t.gemm_wn)
    return "TM=" + std::to_string(t.gemm_tm) + ", TN=" + std::to_string(t.gemm_tn) +
           " are not multiples of WM=" + std::to_string(t.gemm_wm) +
           ", WN=" + std::to_string(t.gemm_wn);
  // conv2d_tiled and conv_transpose_tiled pad their A tile by one column: the largest of the three.
  const size_t local = size_t(t.gemm_tk) * (t.gemm_tm + 1 + t.gemm_tn) * sizeof(float);
  const std::string m =
      group_misfit(info, size_t(t.gemm_tn / t.gemm_wn), size_t(t.gemm_tm / t.gemm_wm), 1, local);
  return m.empty() ? m
                   : "tiles TM=" + std::to_string(t.gemm_tm) + " TN=" + std::to_string(t.gemm_tn) +
                         " TK=" + std::to_string(t.gemm_tk) + " WM=" + std::to_string(t.gemm_wm) +
                         " WN=" + std::to_string(t.gemm_wn) + " need " + m + " (" + info.name + ")";
}

std::string tiled_attention_misfit(const Tuning& t, const DeviceInfo& info) {
  if (t.attn_block_q < 1 || t.attn_block_k < 1) return "attn_block_q/attn_block_k must be positive";
  const size_t local = 2 * size_t(t.attn_block_k) * 64 * sizeof(float);  // kAttentionHeadDim
  const std::string m = group_misfit(info, size_t(t.attn_block_q), 1, 1, local);
  return m.empty()
             ? m
             : "blocks BQ=" + std::to_string(t.attn_block_q) +
                   " BK=" + std::to_string(t.attn_block_k) + " need " + m + " (" + info.name + ")";
}

std::string Tuning::describe() const {
  std::ostringstream s;
  s << "gemm=" << style_name(gemm);
  if (gemm == KernelStyle::CPU) {
    if (gemm_cpu_forced().valid())
      s << "(" << gemm_cpu_forced().str() << ")";
    else
      s << "(per shape: tuned or " << gemm_cpu_heuristic(384).str() << " heuristic)";
    if (gemm_row_chunk_bytes > 0)
      s << "(rows in chunks of " << gemm_row_chunk_bytes / 1024 << " KiB)";
  }
  if (gemm == KernelStyle::Tiled)
    s << "(TM=" << gemm_tm << ",TN=" << gemm_tn << ",TK=" << gemm_tk << ",WM=" << gemm_wm
      << ",WN=" << gemm_wn << ")";
  s << " conv=" << style_name(conv);
  if (conv == KernelStyle::CPU)
    s << "(px " << (conv_cpu_pixels_forced ? "" : "tuned or ") << conv_cpu_pixels[0] << "/"
      << conv_cpu_pixels[1] << "/" << conv_cpu_pixels[2]
      << (conv_cpu_pixels_forced ? "" : " heuristic") << ")";
  if (conv_winograd > 0)
    s << " winograd=F(" << conv_winograd << ",3)";
  else if (conv_winograd < 0 && conv == KernelStyle::CPU)
    s << " winograd=(tuned or direct)";
  if (conv_winograd != 0 && conv == KernelStyle::CPU) {
    if (winograd_run_group > 0)
      s << "(runs of tiles " << winograd_run_group << " a pass)";
    else if (winograd_group_bytes > 0)
      s << "(runs of tiles a pass: their scratch within " << winograd_group_bytes / 1024 << " KiB)";
  }
  s << " attention=" << style_name(attention);
  if (attention == KernelStyle::CPU) {
    if (attn_cpu_queries > 0 && attn_cpu_key_vectors > 0)
      s << "(" << attn_cpu_queries << "x" << 16 * attn_cpu_key_vectors << ")";
    else
      s << "(tuned or " << attn_cpu_heuristic().first << "x" << 16 * attn_cpu_heuristic().second
        << " heuristic)";
  }
  if (attention == KernelStyle::Tiled) s << "(BQ=" << attn_block_q << ",BK=" << attn_block_k << ")";
  return s.str();
}

}  // namespace waft
