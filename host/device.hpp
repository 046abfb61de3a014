// OpenCL platforms and devices: listing, choosing one by index or name, and the context and
// in-order profiling queue that every graph on that device uses.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "host/cl.hpp"
#include "host/program_cache.hpp"
#include "host/tuning.hpp"
#include "host/tuning_db.hpp"

namespace waft {

enum class DeviceClass { CPU, GPU, Other };

struct DeviceInfo {
  int index = 0;  // position in list_devices(), the number --device accepts
  std::string platform_name, platform_version;
  std::string name, vendor, version, driver_version, opencl_c_version, extensions;
  DeviceClass device_class = DeviceClass::Other;
  unsigned compute_units = 0;
  uint64_t global_mem_cache_bytes = 0;  // CL_DEVICE_GLOBAL_MEM_CACHE_SIZE (a CPU's last level)
  uint64_t global_mem_bytes = 0, local_mem_bytes = 0, max_alloc_bytes = 0;
  size_t max_work_group_size = 0;
  size_t max_work_item_sizes[3] = {0, 0, 0};  // per dimension of a work-group
  unsigned base_addr_align_bytes = 0;         // sub-buffer origins must be multiples of this
  bool local_mem_is_dedicated = false;        // CL_LOCAL (true on GPUs), CL_GLOBAL on PoCL
  unsigned native_float_width = 1;  // CL_DEVICE_NATIVE_VECTOR_WIDTH_FLOAT (8: AVX2, 16: AVX-512)
  bool fp16 = false;                // cl_khr_fp16
  bool subgroups = false;           // cl_khr_subgroups or cl_intel_subgroups
  cl::Device device;
  cl::Platform platform;

  std::string type_name() const;
  bool has_extension(const std::string& ext) const;
  // The driver is PoCL (its CPU device here; its quirks: build options, work-group functions).
  bool is_pocl() const;
};

// Every device of every platform, in platform order. Empty when no ICD is installed. The first
// call decides, before any OpenCL call of this engine, whether PoCL's worker threads are pinned
// (pocl_worker_pinning below).
std::vector<DeviceInfo> list_devices();

// Whether PoCL's CPU worker threads are to be pinned, one to each CPU, and why. Unpinned, the
// Linux scheduler was seen to keep PoCL's two workers on one CPU for a whole process: kernels of
// about a millisecond then ran at one core's speed (Zen 5, 2 vCPUs: a GEMM of 128 x 1536 x 384 at
// 160 against 330 GFLOP/s, DAv2S-4 at 272x480 12-15 % slower; bench/RESULTS.md, 2026-12-25).
// PoCL's POCL_AFFINITY=1 pins its worker i to CPU i, which is right only when the process may run
// on every online CPU and they are numbered 0 to n-1 (PoCL starts one worker per online CPU,
// whatever a taskset allows, and its pinning would leave the set), and when PoCL is not told to
// start more workers than there are CPUs (PoCL aborts when it cannot pin a worker). A
// POCL_AFFINITY the user set is kept. The engine sets the variable only while PoCL starts (the
// first list_devices()) and takes it away again, so that child processes decide for themselves.
// A PoCL that another library in the process started first keeps its workers as they are.
struct WorkerPinning {
  bool pin = false;
  // e.g. "one per CPU, CPUs 0-1 (POCL_AFFINITY=1, set by the engine; ...)"
  std::string reason;
};
// The variables that set how many workers PoCL starts (3.1: POCL_MAX_PTHREAD_COUNT and
// POCL_PTHREAD_MIN_THREADS; 4.0 and later: POCL_CPU_MAX_CU_COUNT; 7: POCL_MAX_COMPUTE_UNITS).
extern const char* const kPoclThreadCountVariables[4];
// The rule: `allowed` the CPUs of the process's affinity mask (empty: unknown), `online` the
// online CPUs (below 1: unknown), `affinity` POCL_AFFINITY's value and `thread_counts` the set
// ones of kPoclThreadCountVariables (nullptr: unset).
WorkerPinning pocl_worker_pinning_rule(
    const std::vector<int>& allowed, int online, const char* affinity,
    const std::vector<std::pair<std::string, const char*>>& thread_counts);
// What was decided for this process, once, at the first list_devices().
const WorkerPinning& pocl_worker_pinning();
// Its reason for PoCL's CPU device, what the listings print; "" for any other device.
std::string pocl_worker_threads(const DeviceInfo& d);

// spec: "" (default: the first GPU, else the first CPU, else the first device), a decimal index
// into list_devices(), or a case-insensitive substring of "platform name / device name".
// Throws waft::Error listing the available devices when nothing matches.
DeviceInfo select_device(const std::string& spec);

// The device spec from the WAFT_DEVICE environment variable, or "" when unset.
std::string device_spec_from_env();

// A chosen device with its context and one in-order queue with profiling enabled. Shared by the
// graphs and programs built on it; not copyable (it owns the OpenCL objects).
class Device {
 public:
  explicit Device(const DeviceInfo& info);
  Device(const Device&) = delete;
  Device& operator=(const Device&) = delete;

  // select_device(spec), with spec falling back to WAFT_DEVICE when empty.
  static std::shared_ptr<Device> open(const std::string& spec = "");

  const DeviceInfo& info() const { return info_; }
  const cl::Context& context() const { return context_; }
  cl::CommandQueue& queue() { return queue_; }
  bool is_cpu() const { return info_.device_class == DeviceClass::CPU; }
  // Programs built for this device (memory and disk cache, ProgramCache::default_dir()).
  ProgramCache& programs() { return *programs_; }
  // Kernel choices measured on this device (same folder as the program cache).
  TuningDb& tuning_db() { return *tuning_db_; }
  // The device's own kernel styles and heuristics (Tuning::for_device when it was opened, with
  // the WAFT_* overrides then set): what a graph starts from, and what tells the tuners whether
  // the device itself runs a variant that a graph's Tuning may force (tests).
  const Tuning& tuning() const { return tuning_; }

 private:
  DeviceInfo info_;
  Tuning tuning_;
  cl::Context context_;
  cl::CommandQueue queue_;
  std::unique_ptr<ProgramCache> programs_;
  std::unique_ptr<TuningDb> tuning_db_;
};

}  // namespace waft
