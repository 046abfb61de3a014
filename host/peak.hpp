// The device's ceilings for the roofline: FP32 FMA throughput and copy bandwidth, measured with
// the kernels of kernels/peak.cl (OpenCL events), and cached per device next to the program
// binaries so that waft-bench pays for the measurement once per device, not once per run.
#pragma once

#include <cstddef>
#include <string>

#include "host/tensor.hpp"

namespace waft {

class Device;
class Graph;
struct DeviceInfo;

struct PeakFigures {
  double gflops = 0;         // FP32 FMA throughput, best of the runs (2 flops per FMA lane)
  double gflops_median = 0;  // the median of the same runs
  double gbps = 0;           // copy bandwidth, bytes read + bytes written, best of the runs
  double gbps_median = 0;
  size_t copy_bytes = 0;          // size of each of the two copy buffers
  int runs = 0;                   // timed runs of each kernel
  bool from_cache = false;        // read from the cache file rather than measured in this process
  std::string cache_file;         // where the figures are stored ("" when the cache is off)
  std::string measured_utc;       // when the FMA figure was measured, "YYYY-MM-DD HH:MM UTC"
  std::string copy_measured_utc;  // when the copy figure was ("": with the FMA figure)
  // Set by store_peak where the figure stored before was higher than the one given and was kept.
  bool kept_stored_gflops = false, kept_stored_gbps = false;
};

struct PeakOptions {
  int repeat = 5;              // timed runs of each kernel after one untimed
  double fma_target_ms = 150;  // the FMA kernel's iteration count is scaled to run this long
  size_t copy_bytes = 0;       // 0: max(256 MiB, 4x the device's global memory cache), capped
};

// How kernels/peak.cl is built for this device: on CPUs PEAK_T is one vector register (float16
// on AVX-512, float8 on AVX2: PEAK_LANES floats per work-item) and PEAK_CHAINS FMA chains fill
// the registers (16, 12 on AVX2); on GPUs one float and 16 chains. Exposed for the kernel test.
std::string peak_build_options(const DeviceInfo& device);
int peak_lanes(const DeviceInfo& device);
int peak_chains(const DeviceInfo& device);

// Measures both figures now (a few seconds; the first call on a device also builds peak.cl).
PeakFigures measure_peak(Device& device, const PeakOptions& options = {});

// The cached figures of this device (keyed by platform, device, driver, compute units and the
// source of kernels/peak.cl), measured and stored on a miss or when `remeasure` is set. With the
// cache off (WAFT_CACHE_DIR=off) it measures every time.
PeakFigures device_peak(Device& device, bool remeasure = false, const PeakOptions& options = {});

// Stores figures measured elsewhere (waft-bench-ops peak keeps the best of several rounds) as
// this device's; returns what is stored, with cache_file set ("" when the cache is off or not
// writable). Each of the two figures keeps the higher of the one stored before and the new one
// (kept_stored_*): other load only ever lowers a measured ceiling, and a peak measured at a busy
// moment made every "% of peak" 18 % too high for two sessions (bench/RESULTS.md 2026-12-23).
// The key has the device's compute units and cache size, so another machine of the same name
// (PoCL names a Zen 1 and a Zen 3 alike) starts from its own measurement. Delete the file to
// start over.
PeakFigures store_peak(Device& device, PeakFigures figures);

// The arithmetic floor beside the copy's (waft-bench-ops memory): one node of
// kernels/exp_floor.cl, `items` work-items in groups of `local`, each summing fn(src value - i
// 1e-6) over `iters` passes of src's 1024 floats (a float16 a lane group: iters x 64 x 16
// values) into its float16 of out. fn: exp16_nonpos (values <= 0) or silu16. src and out are float
// tensors of 1024 and 16 x items values.
void add_exp_floor(Graph& g, const std::string& fn, int iters, TensorId src, TensorId out,
                   size_t items, size_t local);

}  // namespace waft
