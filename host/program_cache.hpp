// Builds OpenCL programs once per device and option set, and keeps the compiled binaries on
// disk so that later processes skip the compiler. The disk key covers the device, platform and
// driver versions, the build options and the source, so any change rebuilds.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "host/cl.hpp"

namespace waft {

class Device;
struct DeviceInfo;

struct ProgramCacheStats {
  int memory_hits = 0;  // returned from this process's table
  int disk_hits = 0;    // loaded from a binary on disk (no compiler run)
  int builds = 0;       // compiled from source
};

class ProgramCache {
 public:
  // dir: folder for binaries; "" disables the disk cache. default_dir() is the usual choice.
  // The device owns its cache (Device::programs()); the cache only refers back to it.
  ProgramCache(const Device& device, std::string dir);

  // The program for kernels/<family>.cl built with `options` (e.g. "-DTILE=8"). Build failures
  // throw waft::Error carrying the build log.
  const cl::Program& get(const std::string& family, const std::string& options = "");

  const ProgramCacheStats& stats() const { return stats_; }
  const std::string& dir() const { return dir_; }
  double build_seconds() const { return build_seconds_; }  // time spent compiling or loading

  // WAFT_CACHE_DIR when set ("off" disables), else $XDG_CACHE_HOME/waft-stereo, else
  // ~/.cache/waft-stereo, else "".
  static std::string default_dir();

 private:
  const Device& device_;
  std::string dir_;
  std::map<std::string, cl::Program> programs_;
  ProgramCacheStats stats_;
  double build_seconds_ = 0;
  std::mutex mutex_;
};

// FNV-1a, the hash of the on-disk cache keys (program binaries, tuning, peak), and its 16 hex
// digits.
uint64_t fnv1a(const std::string& s, uint64_t h = 1469598103934665603ull);
std::string hex(uint64_t v);

// The options every program is built with, before the per-family ones.
std::string base_build_options();
// Options for one device (driver quirks), added after the base ones.
std::string device_build_options(const DeviceInfo& d);
// " -DWAFT_WIDE_LOADS" on PoCL's CPU devices, "" elsewhere: global vector accesses as unaligned
// vector moves (kernels/common.cl). Opted into per family, where it was measured to help (Zen
// 3, interleaved rounds of waft-bench-ops memory): InstanceNorm (its apply + SiLU on a
// 136x240x48 map 1.43-2.66 -> 1.03-1.49 ms) and LayerNorm (2040 x 384: 76-89 % -> 84-132 % of a
// copy of the same map). The CPU GEMM ran 5-15 % slower with it (2040x1536x384); the
// convolutions, Winograd, the add, the SiLU and the layout copies did not move.
std::string wide_loads_option(const DeviceInfo& d);
// " -DWAFT_PREFETCH" on PoCL's CPU devices, "" elsewhere: prefetch_bytes, prefetch_l2_bytes and
// prefetch_write_bytes (kernels/common.cl) as prefetch instructions. Opted into per family,
// where it was measured to help (Zen 5, interleaved rounds of waft-bench-ops memory, gemm and
// conv3x3 --kernels-b: bench/RESULTS.md, twenty-fifth and twenty-sixth sessions): the convex
// upsampling, the CPU soft-argmax, the CPU GEMM (its pixel-sized shapes) and the Winograd kernel
// (each tile's next input into L2 and its next outputs owned; the next group's rows asked for at
// the group's start had not moved). The direct convolutions' input did not move.
std::string prefetch_option(const DeviceInfo& d);

}  // namespace waft
