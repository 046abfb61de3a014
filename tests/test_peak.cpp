// kernels/peak.cl against plain loops, Graph::node_bytes against the tensor sizes, the peak
// cache (host/peak.cpp) and the sweep's line fit (bench/plot.cpp). No speed is asserted.
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <memory>

#include "bench/plot.hpp"
#include "host/peak.hpp"
#include "tests/harness.hpp"

using namespace waft;
namespace fs = std::filesystem;

TEST_CASE("peak: the FMA chains and the copy compute what they claim") {
  auto dev = test::device();
  const int lanes = peak_lanes(dev->info());
  const int items = 3, iters = 1000;
  const float a = 0.999f, b = 1e-3f;
  Graph g(dev);
  const TensorId fma_out = g.tensor("fma_out", Shape{1, 1, items, lanes});
  const TensorId src = g.input("src", Shape{1, 1, 4, 16 * 64});
  const TensorId dst = g.tensor("dst", Shape{1, 1, 4, 16 * 64});
  NodeDesc fma;
  fma.name = "fma";
  fma.family = "peak";
  fma.kernel = "peak_fma";
  fma.options = peak_build_options(dev->info());
  fma.args = {Arg::integer(iters), Arg::real(a), Arg::real(b), Arg::out(fma_out)};
  fma.global = {size_t(items)};
  fma.local = {1};
  g.add_node(fma);
  NodeDesc copy = fma;
  copy.name = "copy";
  copy.kernel = "peak_copy";
  copy.args = {Arg::in(src), Arg::out(dst)};
  copy.global = {4 * 64};
  copy.local = {64};
  g.add_node(copy);
  g.mark_output(fma_out);
  g.mark_output(dst);
  const auto sv = test::random_vector(4 * 16 * 64, 3);
  test::run_graph(g, {{src, sv}});

  // Each lane: `chains` chains x_c <- fma(x_c, a, b) from x_c = s + 0.01 (c + 1), s = item *
  // 1e-6, summed in order as the kernel does. std::fma rounds once, as OpenCL's fma must.
  const int chains = peak_chains(dev->info());
  REQUIRE((chains == 8 || chains == 12 || chains == 16));
  std::vector<float> want(size_t(items) * lanes);
  for (int w = 0; w < items; ++w) {
    const float s = float(w) * 1e-6f;
    std::vector<float> x(chains);
    for (int c = 0; c < chains; ++c) x[c] = s + 0.01f * float(c + 1);
    for (int i = 0; i < iters; ++i)
      for (float& v : x) v = std::fma(v, a, b);
    float t = 0;
    for (float v : x) t += v;
    for (int l = 0; l < lanes; ++l) want[size_t(w) * lanes + l] = t;
  }
  // The decimal constants (0.01f * (c + 1) here, literals there) may round differently by an ulp.
  test::check_close(g.read(fma_out), want, 0, 1e-5, "peak_fma");
  test::check_close(g.read(dst), sv, 0, 0, "peak_copy");

  // node_bytes: the FMA node writes items x lanes floats; the copy reads and writes 16 KiB.
  CHECK(g.node_bytes(0) == doctest::Approx(4.0 * items * lanes));
  CHECK(g.node_bytes(1) == doctest::Approx(2.0 * 4 * 16 * 64 * 4));
}

TEST_CASE("exp_floor: the exponentials and SiLUs of the block, summed") {
  // kernels/exp_floor.cl (waft-bench-ops memory's arithmetic floor) against std::exp and
  // x / (1 + e^-x) in double: item w's lanes l sum FN(src[16 j + l] - i * 1e-6) over j < 64
  // and i < iters.
  auto dev = test::device();
  const int items = 2, iters = 3;
  for (const std::string fn : {"exp16_nonpos", "silu16"}) {
    // exp16_nonpos serves max-subtracted logits (<= 0); the SiLU takes both signs.
    const bool exp = fn == "exp16_nonpos";
    const auto src_v = test::random_vector(1024, 21, -8.f, exp ? 0.f : 8.f);
    Graph g(dev);
    const TensorId src = g.input("src", Shape{1, 1, 1, 1024}, DType::F32);
    const TensorId out = g.tensor("out", Shape{1, 1, 1, 16 * items}, DType::F32);
    add_exp_floor(g, fn, iters, src, out, items, 1);
    g.mark_output(out);
    test::run_graph(g, {{src, src_v}});
    std::vector<float> want(16 * items);
    for (int l = 0; l < 16; ++l) {
      double t = 0;
      for (int i = 0; i < iters; ++i)
        for (int j = 0; j < 64; ++j) {
          const double x = double(src_v[16 * j + l] - float(i) * 1e-6f);
          t += exp ? std::exp(x) : x / (1 + std::exp(-x));
        }
      for (int w = 0; w < items; ++w) want[16 * w + l] = float(t);
    }
    test::check_close(g.read(out), want, 1e-4, 1e-5, ("exp_floor " + fn).c_str());
  }
}

TEST_CASE("peak: figures are cached per device and measured again on request") {
  const fs::path dir = fs::temp_directory_path() / ("waft-peak-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const auto owned = test::device_caching_in(dir.string());
  Device& dev = *owned;
  PeakOptions small;
  small.repeat = 2;
  small.fma_target_ms = 5;
  small.copy_bytes = 8 << 20;
  const PeakFigures first = device_peak(dev, false, small);
  CHECK_FALSE(first.from_cache);
  CHECK(std::isfinite(first.gflops));
  CHECK(first.gflops > 0);
  CHECK(first.gbps > 0);
  CHECK(first.gflops >= first.gflops_median);
  CHECK(first.copy_bytes == size_t(8) << 20);
  REQUIRE(fs::exists(first.cache_file));
  CHECK(fs::path(first.cache_file).parent_path() == dir);
  const PeakFigures again = device_peak(dev, false, small);
  CHECK(again.from_cache);
  CHECK(again.gflops == first.gflops);
  CHECK(again.gbps == first.gbps);
  const PeakFigures fresh = device_peak(dev, true, small);
  CHECK_FALSE(fresh.from_cache);
  // A damaged file is measured again, not trusted.
  { std::ofstream(first.cache_file) << "{ not json"; }
  CHECK_FALSE(device_peak(dev, false, small).from_cache);
  fs::remove_all(dir);
}

TEST_CASE("plot: the sweep's least-squares line") {
  // 20 + 5 T exactly: the fit recovers it with no deviation.
  std::vector<SweepPoint> pts;
  for (int t : {1, 2, 4, 8}) pts.push_back({t, 20.0 + 5 * t, 0, 0});
  LineFit f = fit_line(pts);
  CHECK(f.intercept == doctest::Approx(20));
  CHECK(f.slope == doctest::Approx(5));
  CHECK(f.max_rel_dev == doctest::Approx(0).epsilon(1e-12));
  // (1, 2), (2, 6), (3, 7): slope 5/2 and intercept 0 by hand; the worst point is (1, 2),
  // 0.5 from the line, a quarter of its value.
  f = fit_line({{1, 2, 0, 0}, {2, 6, 0, 0}, {3, 7, 0, 0}});
  CHECK(f.slope == doctest::Approx(2.5));
  CHECK(f.intercept == doctest::Approx(0).epsilon(1e-12));
  CHECK(f.max_rel_dev == doctest::Approx(0.25));
  CHECK(plot_can_write("x.PNG"));
  CHECK_FALSE(plot_can_write("x.jpg"));
}

TEST_CASE("peak: the cache keeps each figure's highest measurement") {
  // Other load only lowers a measured ceiling, so a lower figure does not replace a higher one;
  // the FMA and copy figures are kept apart (one busy moment need not hit both).
  const fs::path dir = fs::temp_directory_path() / ("waft-peak-max-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const auto owned = test::device_caching_in(dir.string());
  Device& dev = *owned;
  const auto figures = [](double gflops, double gbps, const char* utc) {
    PeakFigures p;
    p.gflops = gflops;
    p.gflops_median = gflops - 1;
    p.gbps = gbps;
    p.gbps_median = gbps - 1;
    p.copy_bytes = 8 << 20;
    p.runs = 3;
    p.measured_utc = utc;
    return p;
  };
  const PeakFigures a = store_peak(dev, figures(200, 50, "2026-12-23 14:27 UTC"));
  REQUIRE_FALSE(a.cache_file.empty());
  CHECK_FALSE(a.kept_stored_gflops);
  CHECK_FALSE(a.kept_stored_gbps);
  // Busy FMA, better copy: the FMA figure stays, the copy figure is replaced.
  const PeakFigures b = store_peak(dev, figures(180, 60, "2026-12-23 18:16 UTC"));
  CHECK(b.kept_stored_gflops);
  CHECK_FALSE(b.kept_stored_gbps);
  CHECK(b.gflops == 200);
  CHECK(b.gflops_median == 199);
  CHECK(b.gbps == 60);
  CHECK(b.measured_utc == "2026-12-23 14:27 UTC");
  CHECK(b.copy_measured_utc == "2026-12-23 18:16 UTC");
  const PeakFigures cached = device_peak(dev);
  CHECK(cached.from_cache);
  CHECK(cached.gflops == 200);
  CHECK(cached.gbps == 60);
  CHECK(cached.measured_utc == "2026-12-23 14:27 UTC");
  CHECK(cached.copy_measured_utc == "2026-12-23 18:16 UTC");
  // Better FMA, busy copy: the other way round (the copy's time is the stored one).
  const PeakFigures d = store_peak(dev, figures(205, 40, "2026-12-23 18:30 UTC"));
  CHECK_FALSE(d.kept_stored_gflops);
  CHECK(d.kept_stored_gbps);
  CHECK(d.gflops == 205);
  CHECK(d.gbps == 60);
  CHECK(d.measured_utc == "2026-12-23 18:30 UTC");
  CHECK(d.copy_measured_utc == "2026-12-23 18:16 UTC");
  // Both higher: both replaced, one time for both.
  const PeakFigures c = store_peak(dev, figures(210, 61, "2026-12-23 19:00 UTC"));
  CHECK_FALSE(c.kept_stored_gflops);
  CHECK_FALSE(c.kept_stored_gbps);
  CHECK(device_peak(dev).gflops == 210);
  CHECK(device_peak(dev).copy_measured_utc.empty());
  fs::remove_all(dir);
}
