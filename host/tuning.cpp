#include "host/tuning.hpp"

#include <cstdlib>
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

}  // namespace

Tuning Tuning::for_device(const DeviceInfo& info) {
  Tuning t;
  const bool cpu = info.device_class == DeviceClass::CPU || !info.local_mem_is_dedicated;
  t.gemm = t.conv = t.attention = cpu ? KernelStyle::CPU : KernelStyle::Tiled;
  if (cpu && info.native_float_width < 16) {
    // 256-bit vectors (16 registers): 6 rows x 16 columns = 12 accumulator registers.
    t.gemm_cpu_rows = 6;
    t.gemm_cpu_col_vectors = 1;
    // 48 channels (3 vectors = 6 registers a pixel): 2 pixels; 4 spill (measured 8-10 % slower
    // on 136x240x48 -> 48, bench/RESULTS.md).
    t.conv_cpu_pixels[2] = 2;
  }
  if (!cpu) {
    // 64x64 tiles, 4x4 per work-item: 256 work-items, 2 x 64 x 16 floats of local memory (8 KiB).
    // Devices with small work-groups get 32x32 tiles (64 work-items).
    if (info.max_work_group_size < 256) t.gemm_tm = t.gemm_tn = 32;
  }
  env_style("WAFT_GEMM", t.gemm);
  env_style("WAFT_CONV", t.conv);
  env_style("WAFT_ATTENTION", t.attention);
  return t;
}

std::string Tuning::describe() const {
  std::ostringstream s;
  s << "gemm=" << style_name(gemm);
  if (gemm == KernelStyle::CPU)
    s << "(" << gemm_cpu_rows << "x" << 16 * gemm_cpu_col_vectors << ")";
  if (gemm == KernelStyle::Tiled)
    s << "(TM=" << gemm_tm << ",TN=" << gemm_tn << ",TK=" << gemm_tk << ",WM=" << gemm_wm
      << ",WN=" << gemm_wn << ")";
  s << " conv=" << style_name(conv);
  if (conv == KernelStyle::CPU)
    s << "(px " << conv_cpu_pixels[0] << "/" << conv_cpu_pixels[1] << "/" << conv_cpu_pixels[2]
      << ")";
  s << " attention=" << style_name(attention);
  if (attention == KernelStyle::Tiled) s << "(BQ=" << attn_block_q << ",BK=" << attn_block_k << ")";
  return s.str();
}

}  // namespace waft
