#include "tests/harness.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <random>
#include <utility>

#include "host/half.hpp"

namespace waft::test {

namespace {
std::shared_ptr<Device>& device_slot() {
  static std::shared_ptr<Device> d;
  return d;
}
}  // namespace

std::shared_ptr<Device> device() {
  std::shared_ptr<Device>& d = device_slot();
  if (!d) d = Device::open();
  return d;
}

std::shared_ptr<Device> device_caching_in(const std::string& dir) {
  // The suite's device first: opened while WAFT_CACHE_DIR is changed, it would cache there for
  // the rest of the process.
  const DeviceInfo info = device()->info();
  const ScopedEnv cache("WAFT_CACHE_DIR", dir.c_str());
  return std::make_shared<Device>(info);
}

void release_device() {
  device_slot().reset();
}

bool small_shapes() {
  const char* v = std::getenv("WAFT_TEST_SMALL");
  return v && std::string(v) == "1";
}

bool skip_large(double work, const std::string& label, bool tiled) {
  if (!small_shapes() || work <= (tiled ? kSmallWorkTiled : kSmallWork)) return false;
  MESSAGE("WAFT_TEST_SMALL: skipped " << label << " (work " << work << ")");
  return true;
}

std::string data_dir() {
  const char* v = std::getenv("WAFT_TEST_DATA_DIR");
  return v && *v ? std::string(v) : std::string(WAFT_TEST_DATA);
}

DType storage() {
  const char* v = std::getenv("WAFT_TEST_STORAGE");
  if (!v || !*v || std::string(v) == "f32") return DType::F32;
  if (std::string(v) == "f16") return DType::F16;
  FAIL("WAFT_TEST_STORAGE=" << v << ": expected f32 or f16");
  return DType::F32;
}

GraphOptions graph_options() {
  GraphOptions o;
  o.storage = storage();
  return o;
}

std::vector<float> random_vector(size_t n, unsigned seed, float lo, float hi) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(lo, hi);
  std::vector<float> v(n);
  for (float& x : v) x = u(rng);
  round_to_storage(v);
  return v;
}

void round_to_storage(std::vector<float>& v) {
  if (storage() != DType::F16) return;
  const std::vector<uint16_t> h = float_to_half(v);
  half_to_float(h.data(), h.size(), v.data());
}

Diff check_close(const std::vector<float>& got, const std::vector<float>& want, double atol,
                 double rtol, const std::string& label) {
  Diff d;
  REQUIRE_MESSAGE(got.size() == want.size(),
                  label << ": size " << got.size() << " vs " << want.size());
  const bool half = storage() == DType::F16;
  double rms = 0;
  if (half) {
    for (float w : want) rms += std::isfinite(w) ? double(w) * w : 0.0;
    rms = want.empty() ? 0 : std::sqrt(rms / double(want.size()));
  }
  double worst_ratio = -1;
  for (size_t i = 0; i < got.size(); ++i) {
    const double e = std::fabs(double(got[i]) - double(want[i]));
    double tol = atol + rtol * std::fabs(double(want[i]));
    if (half) tol += kHalfStorageTol * (std::fabs(double(want[i])) + rms);
    if (!(e <= tol)) d.ok = false;  // also catches NaN
    if (std::isnan(got[i]) && !std::isnan(want[i])) d.ok = false;
    d.max_abs = std::max(d.max_abs, std::isnan(e) ? INFINITY : e);
    d.max_rel = std::max(d.max_rel, e / std::max(1.0, std::fabs(double(want[i]))));
    const double ratio = std::isnan(e) ? INFINITY : e / tol;
    if (ratio > worst_ratio) {
      worst_ratio = ratio;
      d.worst = i;
    }
  }
  MESSAGE(label << ": max abs err " << d.max_abs << ", max rel err " << d.max_rel << " (tolerance "
                << atol << " + " << rtol << "*|ref|"
                << (half ? " + 2^-10*(|ref| + rms " + std::to_string(rms) + "), f16 storage" : "")
                << ")");
  if (const char* f = std::getenv("WAFT_ERROR_REPORT"); f && *f) {
    std::ofstream out(f, std::ios::app);
    out << label << "\t" << d.max_abs << "\t" << d.max_rel << "\n";
  }
  CHECK_MESSAGE(d.ok, label << ": element " << d.worst << " got "
                            << (got.empty() ? 0.f : got[d.worst]) << ", expected "
                            << (want.empty() ? 0.f : want[d.worst]));
  return d;
}

void run_graph(Graph& g, const std::vector<std::pair<TensorId, std::vector<float>>>& inputs) {
  g.compile();
  for (const auto& [id, data] : inputs) g.write(id, data);
  g.run();
}

std::vector<GemmTile> gemm_tuner_tiles() {
  std::vector<GemmTile> tiles;
  for (int width : {16, 8}) {
    Tuning t;
    t.native_float_width = width;
    std::vector<GemmTile> all = t.gemm_cpu_candidates();
    // The heuristic of every column count the tuners see (it is always measured, and stands
    // where no candidate beats it): 1 to 4 vectors' padding decides it, e.g. 12 x 16 on
    // AVX-512 for 16 columns, not a candidate.
    for (int n = 16; n <= 256; n += 16) all.push_back(t.gemm_cpu_heuristic(n));
    for (const GemmTile& c : all)
      if (std::find(tiles.begin(), tiles.end(), c) == tiles.end()) tiles.push_back(c);
  }
  return tiles;
}

void force_conv_blocking(Tuning& t, const std::array<int, 3>& px, int width) {
  for (int i = 0; i < 3; ++i)
    if (px[i]) t.conv_cpu_pixels[i] = px[i];
  if (px[0] || px[1] || px[2]) t.conv_cpu_pixels_forced = true;
  if (width) t.native_float_width = width;
}

std::string conv_blocking_label(const std::array<int, 3>& px, int width) {
  std::string s;
  if (px[0])
    s += " px" + std::to_string(px[0]) + "/" + std::to_string(px[1]) + "/" + std::to_string(px[2]);
  if (width) s += " width" + std::to_string(width);
  return s;
}

}  // namespace waft::test
