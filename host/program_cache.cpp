#include "host/program_cache.hpp"

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include "host/device.hpp"
#include "host/kernel_source.hpp"

namespace waft {

namespace fs = std::filesystem;

uint64_t fnv1a(const std::string& s, uint64_t h) {
  for (unsigned char c : s) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return h;
}

std::string hex(uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(v));
  return buf;
}

namespace {

bool verbose() {
  const char* v = std::getenv("WAFT_VERBOSE");
  return v && *v && std::string(v) != "0";
}

std::string build_log(const cl::Program& p, const cl::Device& d) {
  try {
    return p.getBuildInfo<CL_PROGRAM_BUILD_LOG>(d);
  } catch (const cl::Error&) {
    return "(no build log available)";
  }
}

// The option on PoCL's CPU devices, "" elsewhere.
std::string on_pocl_cpu(const DeviceInfo& d, const char* option) {
  return d.is_pocl() && d.device_class == DeviceClass::CPU ? option : "";
}

}  // namespace

std::string base_build_options() {
  return "-cl-std=CL1.2 -cl-mad-enable";
}

std::string device_build_options(const DeviceInfo& d) {
  // PoCL accepts no -Wno-* option, and prints "N warnings generated." on stderr, outside the
  // build log, for warnings that say nothing of the kernel: on CPUs without AVX-512 at every
  // float16 value passed to a builtin ("changes the ABI", irrelevant inside one kernel), dozens
  // per program; on AVX-512 CPUs where its LLVM declines the attention's `#pragma unroll 4`
  // ("loop not unrolled"; the hint gained 12 % on Zen 3, and the rolled loop kept on Zen 5
  // measured 3-7 % faster than one unrolled by hand, bench/RESULTS.md 2026-12-24). -w on PoCL;
  // kernel warnings still show on every other driver (GPUs, Oclgrind). WAFT_OUT_OF_LINE: the
  // kernels' rarely taken paths as calls (WAFT_NOINLINE, kernels/common.cl), which cut PoCL's
  // compile of a GEMM or convolution program 1.4-2.9x.
  return on_pocl_cpu(d, "-w -DWAFT_OUT_OF_LINE");
}

std::string wide_loads_option(const DeviceInfo& d) {
  return on_pocl_cpu(d, " -DWAFT_WIDE_LOADS");
}

std::string prefetch_option(const DeviceInfo& d) {
  return on_pocl_cpu(d, " -DWAFT_PREFETCH");
}

std::string ProgramCache::default_dir() {
  if (const char* d = std::getenv("WAFT_CACHE_DIR"); d && *d)
    return std::string(d) == "off" ? std::string() : std::string(d);
  if (const char* x = std::getenv("XDG_CACHE_HOME"); x && *x)
    return std::string(x) + "/waft-stereo";
  if (const char* h = std::getenv("HOME"); h && *h) return std::string(h) + "/.cache/waft-stereo";
  return "";
}

ProgramCache::ProgramCache(const Device& device, std::string dir)
    : device_(device), dir_(std::move(dir)) {}

const cl::Program& ProgramCache::get(const std::string& family, const std::string& options) {
  std::lock_guard<std::mutex> lock(mutex_);
  std::string opts = base_build_options();
  for (const std::string& o : {device_build_options(device_.info()), options})
    if (!o.empty()) opts += " " + o;
  const std::string mem_key = family + "|" + opts;
  if (auto it = programs_.find(mem_key); it != programs_.end()) {
    ++stats_.memory_hits;
    return it->second;
  }
  const auto t0 = std::chrono::steady_clock::now();
  const std::string source = kernel_source(family);
  const DeviceInfo& di = device_.info();
  const std::string key_text = di.platform_name + "|" + di.platform_version + "|" + di.name + "|" +
                               di.version + "|" + di.driver_version + "|" + opts + "|" + source;
  const std::string file =
      dir_.empty() ? std::string() : dir_ + "/" + family + "-" + hex(fnv1a(key_text)) + ".bin";

  cl::Program program;
  bool from_disk = false;
  if (!file.empty()) {
    std::ifstream in(file, std::ios::binary);
    if (in) {
      std::vector<unsigned char> bin((std::istreambuf_iterator<char>(in)),
                                     std::istreambuf_iterator<char>());
      try {
        cl::Program::Binaries bins{bin};
        program = cl::Program(device_.context(), {di.device}, bins);
        program.build({di.device}, opts.c_str());
        from_disk = true;
      } catch (const cl::Error&) {
        from_disk = false;  // stale or foreign binary: fall back to compiling from source
      }
    }
  }
  if (!from_disk) {
    try {
      program = cl::Program(device_.context(), source);
      program.build({di.device}, opts.c_str());
    } catch (const cl::BuildError& e) {
      std::string log;
      for (const auto& l : e.getBuildLog()) log += l.second;
      throw Error("building kernels/" + family + ".cl (" + opts + ") for " + di.name +
                      " failed: " + cl_error_name(e.err()) + "\nbuild log:\n" + log,
                  e.err());
    } catch (const cl::Error& e) {
      throw Error("building kernels/" + family + ".cl (" + opts + ") for " + di.name + " failed: " +
                      cl_error_name(e.err()) + "\nbuild log:\n" + build_log(program, di.device),
                  e.err());
    }
    ++stats_.builds;
    if (verbose()) {
      const std::string log = build_log(program, di.device);
      if (log.find_first_not_of(" \n\r\t") != std::string::npos)
        std::cerr << "waft: build log of kernels/" << family << ".cl:\n" << log << "\n";
    }
    if (!file.empty()) {
      // Write to a temporary name and rename, so a concurrent reader never sees half a file.
      try {
        auto bins = program.getInfo<CL_PROGRAM_BINARIES>();
        if (!bins.empty() && !bins[0].empty()) {
          fs::create_directories(dir_);
          // pid and a counter: processes sharing the folder never write the same temporary.
          static std::atomic<unsigned> serial{0};
          const std::string tmp =
              file + ".tmp" + std::to_string(::getpid()) + "-" + std::to_string(serial++);
          {
            std::ofstream out(tmp, std::ios::binary);
            out.write(reinterpret_cast<const char*>(bins[0].data()),
                      static_cast<std::streamsize>(bins[0].size()));
          }
          fs::rename(tmp, file);
        }
      } catch (const std::exception& e) {
        if (verbose())
          std::cerr << "waft: cannot store program binary " << file << ": " << e.what() << "\n";
      }
    }
  } else {
    ++stats_.disk_hits;
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  build_seconds_ += secs;
  if (verbose())
    std::cerr << "waft: program " << family << " [" << opts << "] "
              << (from_disk ? "loaded from disk cache" : "compiled") << " in " << secs * 1e3
              << " ms\n";
  return programs_.emplace(mem_key, std::move(program)).first->second;
}

}  // namespace waft
