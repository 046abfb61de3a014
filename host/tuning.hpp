// Per-device kernel variants and their compile-time parameters, chosen once per device (CPU-style
// kernels for PoCL and other CPU drivers, local-memory tiles for GPUs). The benchmark prints the
// table; WAFT_GEMM=cpu|tiled overrides the GEMM variant (the tests run both on PoCL).
#pragma once

#include <string>

namespace waft {

struct DeviceInfo;

enum class KernelStyle { CPU, Tiled };

struct Tuning {
  // GEMM, 1x1 convolutions and everything built on the same micro-kernel.
  KernelStyle gemm = KernelStyle::CPU;
  // CPU GEMM micro-tile: rows x (16 * col_vectors) columns per work-item, sized to the vector
  // register file (AVX2: 6 x 16, AVX-512: 8 x 32).
  int gemm_cpu_rows = 8, gemm_cpu_col_vectors = 2;
  // Tiled (GPU) GEMM: a work-group computes TM x TN of C, each work-item WM x WN, K step TK.
  int gemm_tm = 64, gemm_tn = 64, gemm_tk = 16, gemm_wm = 4, gemm_wn = 4;
  // Direct/implicit-GEMM convolutions follow the GEMM style.
  KernelStyle conv = KernelStyle::CPU;
  // CPU conv2d: output pixels per work-item for 1, 2 and 3 float16 vectors of output channels
  // (2, 3, 4, 6 or 8), sized so the accumulators stay in registers.
  int conv_cpu_pixels[3] = {8, 4, 4};
  // Attention: queries per work-group (tiled) and key block length.
  KernelStyle attention = KernelStyle::CPU;
  int attn_block_q = 32, attn_block_k = 32;

  static Tuning for_device(const DeviceInfo& info);
  std::string describe() const;
};

const char* style_name(KernelStyle s);

}  // namespace waft
