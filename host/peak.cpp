#include "host/peak.hpp"

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "host/device.hpp"
#include "host/error.hpp"
#include "host/file_lock.hpp"
#include "host/graph.hpp"
#include "host/kernel_source.hpp"

namespace waft {

namespace {

// CPUs take one vector register's floats per work-item and one work-item per work-group (no
// work-item loop for PoCL to vectorise across, so each vector stays one register); GPUs take one
// float per work-item and get their lanes from the work-group.
bool cpu_style(const DeviceInfo& d) {
  return d.device_class == DeviceClass::CPU || !d.local_mem_is_dedicated;
}

double event_ms(const cl::Event& e) {
  const cl_ulong s = e.getProfilingInfo<CL_PROFILING_COMMAND_START>();
  const cl_ulong t = e.getProfilingInfo<CL_PROFILING_COMMAND_END>();
  return static_cast<double>(t - s) * 1e-6;
}

double median_of(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n == 0 ? 0 : n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

std::string cache_path(Device& device) {
  const std::string dir = device.programs().dir();
  if (dir.empty()) return "";
  const DeviceInfo& d = device.info();
  // The compute units are in the key because POCL_MAX_PTHREAD_COUNT changes them (and the peak);
  // the cache size because a Zen 1 and a Zen 3 virtual machine have the same name in PoCL.
  // Only peak.cl's own text counts, not common.cl's, which every family's edits touch.
  const std::string common = kernel_source("common"), peak = kernel_source("peak");
  const std::string key = d.platform_name + "|" + d.platform_version + "|" + d.name + "|" +
                          d.version + "|" + d.driver_version + "|" +
                          std::to_string(d.compute_units) + "|" +
                          std::to_string(d.global_mem_cache_bytes) + "|" + peak_build_options(d) +
                          "|" + peak.substr(std::min(common.size(), peak.size()));
  char name[40];
  std::snprintf(name, sizeof name, "peak-%016llx.json",
                static_cast<unsigned long long>(fnv1a(key)));
  return dir + "/" + name;
}

}  // namespace

std::string peak_build_options(const DeviceInfo& d) {
  // CPUs: one vector register per chain; 12 chains where there are 16 registers (AVX2).
  const int lanes = peak_lanes(d);
  return std::string("-DPEAK_T=float") + (lanes > 1 ? std::to_string(lanes) : "") +
         " -DPEAK_LANES=" + std::to_string(lanes) +
         " -DPEAK_CHAINS=" + std::to_string(peak_chains(d));
}

int peak_lanes(const DeviceInfo& d) {
  // A CPU's native float vector width: 16 on AVX-512, 8 on AVX2 (narrower CPUs too: a float8
  // is then two registers, and 8 chains of them still fit 16).
  if (!cpu_style(d)) return 1;
  return d.native_float_width >= 16 ? 16 : 8;
}

int peak_chains(const DeviceInfo& d) {
  if (!cpu_style(d) || d.native_float_width >= 16) return 16;
  return d.native_float_width >= 8 ? 12 : 8;
}

PeakFigures measure_peak(Device& device, const PeakOptions& options) {
  const DeviceInfo& di = device.info();
  const bool cpu = cpu_style(di);
  const int lanes = peak_lanes(di);
  const int repeat = std::max(1, options.repeat);
  PeakFigures out;
  out.runs = repeat;
  {
    const std::time_t now = std::time(nullptr);
    std::tm utc{};
    gmtime_r(&now, &utc);
    char buf[32];
    std::strftime(buf, sizeof buf, "%Y-%m-%d %H:%M UTC", &utc);
    out.measured_utc = buf;
  }
  const cl::Program& program = device.programs().get("peak", peak_build_options(di));
  cl::CommandQueue& q = device.queue();

  // --- FMA throughput ----------------------------------------------------------------------
  // CPUs: 8 work-groups of one work-item per compute unit, so every thread gets equal work;
  // GPUs: 2048 work-items per compute unit in groups of 256 (or the device's maximum).
  const size_t local = cpu ? 1 : std::min<size_t>(256, di.max_work_group_size);
  const size_t global =
      cpu ? size_t(di.compute_units) * 8 : size_t(di.compute_units) * 2048 / local * local;
  cl_try("measuring the FMA peak of " + di.name, [&] {
    cl::Buffer sink(device.context(), CL_MEM_WRITE_ONLY, global * lanes * sizeof(float));
    cl::Kernel k(program, "peak_fma");
    k.setArg(1, 0.999999f);
    k.setArg(2, 1e-7f);
    k.setArg(3, sink);
    auto run = [&](int iters) {
      k.setArg(0, iters);
      cl::Event e;
      q.enqueueNDRangeKernel(k, cl::NullRange, cl::NDRange(global), cl::NDRange(local), nullptr,
                             &e);
      e.wait();
      return event_ms(e);
    };
    // The first launch also compiles the work-group function on PoCL: calibrate after it,
    // from a few iterations up (a simulator such as Oclgrind runs millions of times slower).
    int iters = 16;
    run(iters);
    double ms = run(iters);
    while (ms < 5 && iters < (1 << 27)) {
      iters *= 8;
      ms = run(iters);
    }
    const double scaled = iters * options.fma_target_ms / std::max(ms, 1e-3);
    iters = static_cast<int>(std::clamp(scaled, 16.0, 2.0e9));
    const double flops = 2.0 * peak_chains(di) * lanes * double(global) * iters;
    std::vector<double> g;
    for (int r = 0; r < repeat; ++r) g.push_back(flops / (run(iters) * 1e6));
    out.gflops = *std::max_element(g.begin(), g.end());
    out.gflops_median = median_of(g);
  });

  // --- copy bandwidth ----------------------------------------------------------------------
  size_t bytes = options.copy_bytes;
  if (bytes == 0) {
    const uint64_t cache = di.device.getInfo<CL_DEVICE_GLOBAL_MEM_CACHE_SIZE>();
    bytes = std::max<uint64_t>(uint64_t(256) << 20, 4 * cache);
    // Two buffers: at most a quarter of the device's memory each, and 1 GiB.
    bytes =
        std::min<uint64_t>({bytes, di.max_alloc_bytes, di.global_mem_bytes / 4, uint64_t(1) << 30});
  }
  const size_t line = 16 * sizeof(float);
  const size_t copy_local = std::min<size_t>(1024, di.max_work_group_size);
  bytes = std::max(bytes / (line * copy_local), size_t(1)) * line * copy_local;
  out.copy_bytes = bytes;
  cl_try("measuring the copy bandwidth of " + di.name, [&] {
    cl::Buffer src(device.context(), CL_MEM_READ_ONLY, bytes);
    cl::Buffer dst(device.context(), CL_MEM_WRITE_ONLY, bytes);
    // Touch every page of both first, so that no run pays for the first-touch page faults.
    q.enqueueFillBuffer(src, 1.0f, 0, bytes);
    q.enqueueFillBuffer(dst, 0.0f, 0, bytes);
    cl::Kernel k(program, "peak_copy");
    k.setArg(0, src);
    k.setArg(1, dst);
    auto run = [&] {
      cl::Event e;
      q.enqueueNDRangeKernel(k, cl::NullRange, cl::NDRange(bytes / line), cl::NDRange(copy_local),
                             nullptr, &e);
      e.wait();
      return event_ms(e);
    };
    // A trial over the first 1/64 (at least one work-group): a device that would take more
    // than a second for the whole buffers (a simulator) is measured at the trial's size.
    const size_t full = bytes;
    bytes = std::max(full / 64 / (line * copy_local), size_t(1)) * line * copy_local;
    run();
    const double trial_ms = run();
    if (trial_ms * double(full) / double(bytes) <= 1000) bytes = full;
    out.copy_bytes = bytes;
    run();
    std::vector<double> g;
    for (int r = 0; r < repeat; ++r) g.push_back(2.0 * double(bytes) / (run() * 1e6));
    out.gbps = *std::max_element(g.begin(), g.end());
    out.gbps_median = median_of(g);
  });
  return out;
}

namespace {

// The figures stored in `file`, if it holds valid ones.
std::optional<PeakFigures> read_peak_file(const std::string& file) {
  std::ifstream in(file);
  if (!in) return std::nullopt;
  try {
    const auto j = nlohmann::json::parse(in);
    PeakFigures p;
    p.gflops = j.at("gflops").get<double>();
    p.gflops_median = j.at("gflops_median").get<double>();
    p.gbps = j.at("gbps").get<double>();
    p.gbps_median = j.at("gbps_median").get<double>();
    p.copy_bytes = j.at("copy_bytes").get<size_t>();
    p.runs = j.at("runs").get<int>();
    p.measured_utc = j.value("measured_utc", "");
    p.copy_measured_utc = j.value("copy_measured_utc", "");
    p.from_cache = true;
    p.cache_file = file;
    if (p.gflops > 0 && p.gbps > 0) return p;
  } catch (const std::exception&) {
    // A damaged or foreign file: measured again and replaced.
  }
  return std::nullopt;
}

}  // namespace

PeakFigures device_peak(Device& device, bool remeasure, const PeakOptions& options) {
  const std::string file = cache_path(device);
  if (!file.empty() && !remeasure) {
    if (auto p = read_peak_file(file)) return *p;
  }
  return store_peak(device, measure_peak(device, options));
}

PeakFigures store_peak(Device& device, PeakFigures p) {
  const std::string file = cache_path(device);
  p.cache_file = file;
  p.from_cache = false;
  if (file.empty()) return p;
  // Read, merged and written under the cache's lock (update_shared_file): a concurrent
  // process's higher figure is then read before this one is written, never overwritten by it.
  // A cache that cannot be written costs a measurement next time, nothing more.
  const auto merge = [&] {
    if (const auto before = read_peak_file(file)) {
      // When each figure was measured (copy_measured_utc "" means with the FMA figure).
      const auto copy_utc = [](const PeakFigures& f) {
        return f.copy_measured_utc.empty() ? f.measured_utc : f.copy_measured_utc;
      };
      const std::string fma_utc = before->gflops > p.gflops ? before->measured_utc : p.measured_utc;
      const std::string bw_utc = before->gbps > p.gbps ? copy_utc(*before) : copy_utc(p);
      p.kept_stored_gflops = before->gflops > p.gflops;
      p.kept_stored_gbps = before->gbps > p.gbps;
      if (p.kept_stored_gflops) {
        p.gflops = before->gflops;
        p.gflops_median = before->gflops_median;
        p.runs = before->runs;
      }
      if (p.kept_stored_gbps) {
        p.gbps = before->gbps;
        p.gbps_median = before->gbps_median;
        p.copy_bytes = before->copy_bytes;
      }
      p.measured_utc = fma_utc;
      p.copy_measured_utc = bw_utc == fma_utc ? std::string() : bw_utc;
    }
    const nlohmann::json j = {{"device", device.info().name},
                              {"driver", device.info().driver_version},
                              {"compute_units", device.info().compute_units},
                              {"gflops", p.gflops},
                              {"gflops_median", p.gflops_median},
                              {"gbps", p.gbps},
                              {"gbps_median", p.gbps_median},
                              {"copy_bytes", p.copy_bytes},
                              {"runs", p.runs},
                              {"measured_utc", p.measured_utc},
                              {"copy_measured_utc", p.copy_measured_utc}};
    return j.dump(1) + "\n";
  };
  try {
    update_shared_file(file, merge);
  } catch (const std::exception&) {
    p.cache_file.clear();
  }
  return p;
}

void add_exp_floor(Graph& g, const std::string& fn, int iters, TensorId src, TensorId out,
                   size_t items, size_t local) {
  if (fn != "exp16_nonpos" && fn != "silu16")
    throw Error("exp_floor: unknown function '" + fn + "' (exp16_nonpos or silu16)");
  NodeDesc n;
  n.name = "exp_floor." + fn;
  n.family = "exp_floor";
  n.kernel = "exp_floor";
  n.options = "-DFLOOR_FN=" + fn;
  n.args = {Arg::integer(iters), Arg::in(src), Arg::out(out)};
  n.global = {items};
  n.local = {local};
  g.add_node(n);
}

}  // namespace waft
