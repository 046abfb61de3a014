#include "host/device.hpp"

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <mutex>
#include <sstream>

#include "host/parallel.hpp"

namespace waft {

namespace {

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

std::string trim(std::string s) {
  while (!s.empty() && (s.back() == '\0' || std::isspace(static_cast<unsigned char>(s.back()))))
    s.pop_back();
  return s;
}

DeviceInfo describe(const cl::Platform& p, const cl::Device& d, int index) {
  DeviceInfo i;
  i.index = index;
  i.platform = p;
  i.device = d;
  i.platform_name = trim(p.getInfo<CL_PLATFORM_NAME>());
  i.platform_version = trim(p.getInfo<CL_PLATFORM_VERSION>());
  i.name = trim(d.getInfo<CL_DEVICE_NAME>());
  i.vendor = trim(d.getInfo<CL_DEVICE_VENDOR>());
  i.version = trim(d.getInfo<CL_DEVICE_VERSION>());
  i.driver_version = trim(d.getInfo<CL_DRIVER_VERSION>());
  i.opencl_c_version = trim(d.getInfo<CL_DEVICE_OPENCL_C_VERSION>());
  i.extensions = trim(d.getInfo<CL_DEVICE_EXTENSIONS>());
  const cl_device_type t = d.getInfo<CL_DEVICE_TYPE>();
  i.device_class = (t & CL_DEVICE_TYPE_GPU)   ? DeviceClass::GPU
                   : (t & CL_DEVICE_TYPE_CPU) ? DeviceClass::CPU
                                              : DeviceClass::Other;
  i.compute_units = d.getInfo<CL_DEVICE_MAX_COMPUTE_UNITS>();
  i.global_mem_cache_bytes = d.getInfo<CL_DEVICE_GLOBAL_MEM_CACHE_SIZE>();
  i.global_mem_bytes = d.getInfo<CL_DEVICE_GLOBAL_MEM_SIZE>();
  i.local_mem_bytes = d.getInfo<CL_DEVICE_LOCAL_MEM_SIZE>();
  i.max_alloc_bytes = d.getInfo<CL_DEVICE_MAX_MEM_ALLOC_SIZE>();
  i.max_work_group_size = d.getInfo<CL_DEVICE_MAX_WORK_GROUP_SIZE>();
  const std::vector<size_t> items = d.getInfo<CL_DEVICE_MAX_WORK_ITEM_SIZES>();
  for (size_t k = 0; k < 3; ++k) i.max_work_item_sizes[k] = k < items.size() ? items[k] : 1;
  i.base_addr_align_bytes = std::max<unsigned>(d.getInfo<CL_DEVICE_MEM_BASE_ADDR_ALIGN>() / 8, 4);
  i.local_mem_is_dedicated = d.getInfo<CL_DEVICE_LOCAL_MEM_TYPE>() == CL_LOCAL;
  i.native_float_width = d.getInfo<CL_DEVICE_NATIVE_VECTOR_WIDTH_FLOAT>();
  i.fp16 = i.has_extension("cl_khr_fp16");
  i.subgroups = i.has_extension("cl_khr_subgroups") || i.has_extension("cl_intel_subgroups");
  return i;
}

}  // namespace

std::string DeviceInfo::type_name() const {
  switch (device_class) {
    case DeviceClass::CPU:
      return "CPU";
    case DeviceClass::GPU:
      return "GPU";
    default:
      return "other";
  }
}

bool DeviceInfo::is_pocl() const {
  return platform_name.find("Portable Computing Language") != std::string::npos;
}

bool DeviceInfo::has_extension(const std::string& ext) const {
  std::istringstream in(extensions);
  std::string e;
  while (in >> e)
    if (e == ext) return true;
  return false;
}

namespace {

std::string cpu_range(int n) {
  return n == 1 ? "CPU 0" : "CPUs 0-" + std::to_string(n - 1);
}

}  // namespace

const char* const kPoclThreadCountVariables[4] = {
    "POCL_MAX_PTHREAD_COUNT", "POCL_PTHREAD_MIN_THREADS", "POCL_CPU_MAX_CU_COUNT",
    "POCL_MAX_COMPUTE_UNITS"};

WorkerPinning pocl_worker_pinning_rule(
    const std::vector<int>& allowed, int online, const char* affinity,
    const std::vector<std::pair<std::string, const char*>>& thread_counts) {
  if (affinity)
    return {false, std::string("left to PoCL: POCL_AFFINITY=") + affinity + " set by the user"};
  const int n = static_cast<int>(allowed.size());
  if (n == 0 || online < 1) return {false, "not pinned: the process's CPUs could not be read"};
  std::vector<int> sorted = allowed;
  std::sort(sorted.begin(), sorted.end());
  bool contiguous = true;
  for (int i = 0; i < n && contiguous; ++i) contiguous = sorted[i] == i;
  if (n != online)
    return {false, "not pinned: the process may run on " + std::to_string(n) + " of the " +
                       std::to_string(online) +
                       " online CPUs (a taskset or cpuset), and PoCL would pin its workers to "
                       "CPUs 0 to " +
                       std::to_string(online - 1) + " (POCL_AFFINITY=1 pins them anyway)"};
  if (!contiguous)
    return {false, "not pinned: the CPUs are not numbered 0 to " + std::to_string(n - 1) +
                       ", the ones PoCL would pin its workers to (POCL_AFFINITY=1 pins them "
                       "anyway)"};
  for (const auto& [name, value] : thread_counts) {
    if (!value) continue;
    char* end = nullptr;
    const long v = std::strtol(value, &end, 10);
    if (end == value || *end != '\0' || v < 1 || v > n)
      return {false, "not pinned: " + name + "=" + value + " is not a thread count from 1 to the " +
                         std::to_string(n) + " CPUs"};
  }
  return {true, "one per CPU, " + cpu_range(n) +
                    " (POCL_AFFINITY=1, set by the engine; POCL_AFFINITY=0 leaves them to the "
                    "scheduler)"};
}

namespace {

bool g_affinity_set_by_engine = false;  // written once, in pocl_worker_pinning's initialiser

}  // namespace

const WorkerPinning& pocl_worker_pinning() {
  static const WorkerPinning decided = [] {
    const std::vector<int> allowed = affinity_cpus();
    const int online = static_cast<int>(sysconf(_SC_NPROCESSORS_ONLN));
    std::vector<std::pair<std::string, const char*>> counts;
    for (const char* v : kPoclThreadCountVariables) counts.emplace_back(v, std::getenv(v));
    WorkerPinning w =
        pocl_worker_pinning_rule(allowed, online, std::getenv("POCL_AFFINITY"), counts);
    // Before this engine's first OpenCL call: PoCL reads the variable when it starts its
    // workers. Like any setenv it must not race another thread's getenv (see Device::Device).
    if (w.pin) g_affinity_set_by_engine = ::setenv("POCL_AFFINITY", "1", 0) == 0;
    return w;
  }();
  return decided;
}

std::string pocl_worker_threads(const DeviceInfo& d) {
  return d.is_pocl() && d.device_class == DeviceClass::CPU ? pocl_worker_pinning().reason : "";
}

std::vector<DeviceInfo> list_devices() {
  pocl_worker_pinning();
  // Once PoCL has listed its devices it has started its workers and read POCL_AFFINITY: the
  // variable the engine set goes again (on every way out), so that child processes, perhaps
  // under a taskset, apply the rule for themselves instead of taking it for the user's.
  struct TakeAffinityBack {
    ~TakeAffinityBack() {
      static std::once_flag once;
      std::call_once(once, [] {
        if (g_affinity_set_by_engine) ::unsetenv("POCL_AFFINITY");
      });
    }
  } take_back;
  std::vector<DeviceInfo> out;
  std::vector<cl::Platform> platforms;
  // No ICD or no platform is not an error here: the caller reports "no OpenCL device".
  if (cl::Platform::get(&platforms) != CL_SUCCESS) return out;
  for (const auto& p : platforms) {
    std::vector<cl::Device> devices;
    try {
      p.getDevices(CL_DEVICE_TYPE_ALL, &devices);
    } catch (const cl::Error&) {
      continue;  // a platform with no devices answers CL_DEVICE_NOT_FOUND
    }
    for (const auto& d : devices) out.push_back(describe(p, d, static_cast<int>(out.size())));
  }
  return out;
}

std::string device_spec_from_env() {
  const char* s = std::getenv("WAFT_DEVICE");
  return s ? std::string(s) : std::string();
}

DeviceInfo select_device(const std::string& spec) {
  std::vector<DeviceInfo> all = cl_try("listing OpenCL devices", list_devices);
  if (all.empty())
    throw Error(
        "no OpenCL device found: install an OpenCL driver (for the CPU: apt-get install "
        "pocl-opencl-icd)");
  if (spec.empty()) {
    for (auto cls : {DeviceClass::GPU, DeviceClass::CPU})
      for (const auto& d : all)
        if (d.device_class == cls) return d;
    return all.front();
  }
  const bool numeric =
      std::all_of(spec.begin(), spec.end(), [](unsigned char c) { return std::isdigit(c); });
  if (numeric) {
    const long idx = std::strtol(spec.c_str(), nullptr, 10);
    if (idx >= 0 && idx < static_cast<long>(all.size())) return all[idx];
  } else {
    const std::string want = lower(spec);
    for (const auto& d : all)
      if (lower(d.platform_name + " / " + d.name).find(want) != std::string::npos) return d;
  }
  std::ostringstream msg;
  msg << "no OpenCL device matches '" << spec << "'; available devices:";
  for (const auto& d : all)
    msg << "\n  " << d.index << ": " << d.name << " (" << d.platform_name << ", " << d.type_name()
        << ")";
  throw Error(msg.str());
}

Device::Device(const DeviceInfo& info) : info_(info), tuning_(Tuning::for_device(info)) {
  // PoCL compiles, besides the work-group function that a program binary holds for each kernel
  // (clGetProgramInfo(CL_PROGRAM_BINARIES), which the program cache stores), one more per kernel
  // and local size at its first launch, unless work-group specialisation is off. Off, a first
  // use of DAv2S-4 at 544x960 compiled 70 functions instead of 122 (Zen 5: 125 -> 73 s, with
  // the inference as fast to within the host's noise; bench/RESULTS.md 2026-12-24, twenty-second
  // session). PoCL reads the variable at each launch; a value the user set stays. Once a
  // process, before this engine's first kernel runs; it holds for the whole process (other PoCL
  // users in it too), and like any setenv it must not race another thread's getenv: a host that
  // runs threads reading the environment opens its first PoCL device before them, or sets the
  // variable itself.
  if (info_.is_pocl()) {
    static std::once_flag once;
    std::call_once(once, [] { ::setenv("POCL_WORK_GROUP_SPECIALIZATION", "0", 0); });
  }
  cl_try("creating the OpenCL context for " + info_.name, [&] {
    context_ = cl::Context(info_.device);
    queue_ = cl::CommandQueue(context_, info_.device, CL_QUEUE_PROFILING_ENABLE);
  });
  programs_ = std::make_unique<ProgramCache>(*this, ProgramCache::default_dir());
  tuning_db_ = std::make_unique<TuningDb>(info_, ProgramCache::default_dir());
}

std::shared_ptr<Device> Device::open(const std::string& spec) {
  return std::make_shared<Device>(select_device(spec.empty() ? device_spec_from_env() : spec));
}

}  // namespace waft
