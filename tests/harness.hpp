// Shared helpers of the kernel tests: the device under test, seeded random data, and a
// comparison that reports the largest error seen against the CPU reference.
#pragma once

#include <doctest/doctest.h>

#include <array>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "host/device.hpp"
#include "host/graph.hpp"
#include "host/scoped_env.hpp"

namespace waft::test {

// The device the suite runs on: WAFT_DEVICE, else the default choice. Opened once per process.
std::shared_ptr<Device> device();
// Drops the suite's reference to the device (tests/test_main.cpp, after the last test), so that
// its OpenCL objects are released before exit() rather than by a static destructor: Oclgrind
// 21.10 corrupts its heap on an OpenCL call made after exit() began (scripts/test_oclgrind.sh).
void release_device();
// An environment variable set (or, with nullptr, unset) for a scope (host/scoped_env.hpp): the
// old value, or its absence, comes back when the scope ends, a failing REQUIRE included.
using waft::ScopedEnv;

// Another device object for the suite's device that caches in `dir` (WAFT_CACHE_DIR while it
// opens): its programs, peak file and tuning choices. "off" keeps the choices in this process's
// memory, so a test may store choices without touching the cache; its programs are then built
// without the engine's disk cache (PoCL's still serves).
std::shared_ptr<Device> device_caching_in(const std::string& dir);
inline std::shared_ptr<Device> device_with_memory_tuning() {
  return device_caching_in("off");
}

// WAFT_TEST_SMALL=1 (set by scripts/test_oclgrind.sh): the GPU simulator runs a work-item about
// four orders of magnitude slower than PoCL, so the kernel tests keep the cases whose work
// (multiply-adds or elements, as each test counts it) is at most kSmallWork, or kSmallWorkTiled
// for the tiled variants (the simulator's reason to be: local memory, barriers, several groups
// and partial tiles), and the model test runs the smallest fixture input only. Unset, every case
// runs.
bool small_shapes();
constexpr double kSmallWork = 2e5, kSmallWorkTiled = 1.5e6;
// True, with a MESSAGE naming `label`, when small_shapes() and work exceeds the limit.
bool skip_large(double work, const std::string& label, bool tiled = false);

// The committed test data (tests/data): WAFT_TEST_DATA_DIR when set (a tree carried to another
// machine, bench/gpu_check.sh), else the source tree this binary was built from.
std::string data_dir();

// WAFT_TEST_STORAGE=f16 (scripts/test.sh's half-storage pass): the kernel tests build their
// graphs with half storage (test::graph_options()), random_vector() gives values that half
// represents exactly (so the plain-loop references see the device's inputs), and check_close()
// widens every tolerance by what storing the result in half may add: two half ulps of the value
// plus two of the reference's root mean square (kHalfStorageTol = 2^-10 each; the rms term
// covers results that pass through a stored intermediate or cancel). Unset: float storage.
DType storage();
GraphOptions graph_options();
constexpr double kHalfStorageTol = 1.0 / 1024;

// The whole network in half storage against float64 (tests/test_model.cpp, test_api, test_cli):
// the bar is the official code's own run with every tensor stored in half and every op in
// float32 (f16_half_emulated in the fixture's lowp.json), the same numerics as ours with the
// rounding at other places. The mean absolute error may be kHalfMeanFactor times its, the largest
// kHalfMaxFactor times. The largest error of a half-storage run is one draw of a chaotic
// quantity: runs of this engine whose float32 arithmetic differs by a rounding here and there (a
// tuner's choice of blocking, the attention's base-2 exponential) put it anywhere from 0.5 to 2.2
// times the official run's on the tiny-s inputs (2026-12-17), where the means stay within 1.5.
constexpr double kHalfMeanFactor = 2, kHalfMaxFactor = 3;

// n values uniform in [lo, hi), deterministic in seed (rounded to half under f16 storage).
std::vector<float> random_vector(size_t n, unsigned seed, float lo = -1.f, float hi = 1.f);
// Rounds test inputs made some other way to what the storage holds (nothing under f32).
void round_to_storage(std::vector<float>& v);

struct Diff {
  double max_abs = 0;  // max |got - want|
  double max_rel = 0;  // max |got - want| / max(|want|, 1)
  size_t worst = 0;    // index of the worst element (by the tolerance ratio)
  bool ok = true;
};

// Element-wise |got - want| <= atol + rtol * |want| (+ the half-storage allowance above, under
// WAFT_TEST_STORAGE=f16). Prints the largest error under `label`
// (and appends it to the file named by WAFT_ERROR_REPORT, for the issue notes), and CHECKs.
Diff check_close(const std::vector<float>& got, const std::vector<float>& want, double atol,
                 double rtol, const std::string& label);

// The CPU convolutions' blocking forced for a test (tests/test_conv2d.cpp, test_conv_transpose):
// px, the pixels a work-item for 1/2/3 channel vectors ({0, 0, 0}: the device's, tuned or not);
// width, the native float width the channel block follows (0: the device's; 8 takes one vector,
// 16 the channel-count rule, ops::conv2d_vectors), so every blocking runs on every machine.
// conv_blocking_label: " px8/4/2 width16", or "" for the device's.
void force_conv_blocking(Tuning& t, const std::array<int, 3>& px, int width);
std::string conv_blocking_label(const std::array<int, 3>& px, int width);

// Every CPU GEMM micro-tile the tuner may pick (Tuning::gemm_cpu_candidates) on 512-bit and on
// 256-bit devices, each once, so that every tile runs on every machine.
std::vector<GemmTile> gemm_tuner_tiles();

// Builds and runs a graph whose inputs are filled from `inputs` (in the order they were declared).
void run_graph(Graph& g, const std::vector<std::pair<TensorId, std::vector<float>>>& inputs);

}  // namespace waft::test
