// The host graph: memory planning (reuse without overlap), replay, profiling, and the program
// cache (disk hits, build errors carrying the log).
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "host/ops/conv2d.hpp"
#include "host/ops/eltwise.hpp"
#include "host/ops/gemm.hpp"
#include "host/program_cache.hpp"
#include "tests/harness.hpp"

using namespace waft;
namespace fs = std::filesystem;

namespace {

// A chain with branches: lifetimes of different lengths so that the planner has choices.
struct Chain {
  TensorId x, out;
  std::vector<TensorId> all;
};

Chain build_chain(Graph& g) {
  Chain c;
  const Shape s{1, 9, 11, 40};
  c.x = g.input("x", s);
  TensorId a = ops::gelu(g, "a", c.x);
  TensorId b = ops::unary(g, "b", a, ops::Act::None, 0.5f, 1.f);
  TensorId d = ops::silu(g, "d", b);
  TensorId e = ops::add(g, "e", d, a);  // keeps `a` alive across b and d
  const auto w = ops::upload_linear(g, "fc", test::random_vector(40 * 40, 5),
                                    test::random_vector(40, 6), 40, 40, ops::Act::Gelu);
  TensorId f = ops::linear(g, "f", e, w);
  TensorId h = ops::unary(g, "h", f, ops::Act::Silu, 2.f, 0.f);
  c.out = ops::add(g, "out", h, e);
  g.mark_output(c.out);
  c.all = {c.x, a, b, d, e, f, h, c.out};
  return c;
}

}  // namespace

TEST_CASE("graph: planner reuses buffers only between disjoint lifetimes") {
  Graph g(test::device(), test::graph_options());
  const Chain c = build_chain(g);
  g.compile();
  const MemoryPlan& p = g.memory_plan();
  CHECK(p.peak_bytes < p.sum_bytes);  // some reuse happened
  int shared_pairs = 0;
  for (size_t i = 0; i < c.all.size(); ++i)
    for (size_t j = i + 1; j < c.all.size(); ++j) {
      const TensorDesc& a = g.desc(c.all[i]);
      const TensorDesc& b = g.desc(c.all[j]);
      if (!g.share_memory(c.all[i], c.all[j])) continue;
      ++shared_pairs;
      const bool disjoint = a.last_use < b.first_use || b.last_use < a.first_use;
      CHECK_MESSAGE(disjoint, a.name << " [" << a.first_use << "," << a.last_use << "] shares with "
                                     << b.name << " [" << b.first_use << "," << b.last_use << "]");
    }
  CHECK(shared_pairs > 0);
  MESSAGE("chain: peak " << p.peak_bytes << " B, sum " << p.sum_bytes << " B, shared pairs "
                         << shared_pairs);
}

TEST_CASE("graph: results with reuse equal results without, and replays are identical") {
  const auto xv = test::random_vector(9 * 11 * 40, 7, -3.f, 3.f);
  Graph g1(test::device());
  const Chain c1 = build_chain(g1);
  test::run_graph(g1, {{c1.x, xv}});
  const auto first = g1.read(c1.out);
  g1.run();  // replay without rewriting the input
  const auto second = g1.read(c1.out);
  CHECK(first == second);

  GraphOptions no_reuse;
  no_reuse.reuse_memory = false;
  Graph g2(test::device(), no_reuse);
  const Chain c2 = build_chain(g2);
  test::run_graph(g2, {{c2.x, xv}});
  CHECK(g2.memory_plan().peak_bytes == g2.memory_plan().sum_bytes);
  CHECK(g2.read(c2.out) == first);  // same kernels, same order: bit-identical
}

namespace {

// y[m, o] = sum_k a[m, k] w[o, k] + bias[o] + r[m, o]: the plain-loop form of a linear layer
// with a residual, in double.
std::vector<float> linear_residual_ref(const std::vector<float>& a, const std::vector<float>& w,
                                       const std::vector<float>& bias, const std::vector<float>& r,
                                       int rows, int in, int out) {
  std::vector<float> y(size_t(rows) * out);
  for (int m = 0; m < rows; ++m)
    for (int o = 0; o < out; ++o) {
      double acc = bias[o] + double(r[size_t(m) * out + o]);
      for (int k = 0; k < in; ++k) acc += double(a[size_t(m) * in + k]) * w[size_t(o) * in + k];
      y[size_t(m) * out + o] = float(acc);
    }
  return y;
}

// Residual blocks as the network has them: b and a from x; y1 = fc1(a) + b, where b dies
// (written over); y2 = fc2(a) + y1, where y1 dies (a chain: the same bytes again); z = fc3(a) +
// c, where c lives on (kept); u = fc4(y2) + x, x an input (kept); out = z + c + u.
struct ResidualGraph {
  TensorId x, b, c, y1, y2, z, u, out;
};
ResidualGraph build_residuals(Graph& g, int rows, int width) {
  ResidualGraph r;
  auto fc = [&](const char* name, unsigned seed) {
    return ops::upload_linear(g, name,
                              test::random_vector(size_t(width) * width, seed, -0.3f, 0.3f),
                              test::random_vector(width, seed + 1), width, width);
  };
  r.x = g.input("x", Shape{1, 1, rows, width});
  const TensorId a = ops::linear(g, "a", r.x, fc("a", 11));
  r.b = ops::linear(g, "b", r.x, fc("b", 13));
  r.c = ops::linear(g, "c", r.x, fc("c", 15));
  auto with_residual = [&](const char* name, TensorId in, TensorId res, unsigned seed) {
    ops::GemmEpilogue e;
    e.residual = res;
    return ops::linear(g, name, in, fc(name, seed), e);
  };
  r.y1 = with_residual("y1", a, r.b, 17);
  r.y2 = with_residual("y2", a, r.y1, 19);
  r.z = with_residual("z", a, r.c, 21);
  r.u = with_residual("u", r.y2, r.x, 23);
  r.out = ops::add(g, "out", ops::add(g, "zc", r.z, r.c), r.u);
  g.mark_output(r.out);
  return r;
}

}  // namespace

// A graph of build_residuals with the GEMMs of `style` (weights packed for it).
std::unique_ptr<Graph> residual_graph(KernelStyle style, bool reuse, int rows, int width,
                                      ResidualGraph& r) {
  GraphOptions o = test::graph_options();
  o.reuse_memory = reuse;
  auto g = std::make_unique<Graph>(test::device(), o);
  Tuning t = g->tuning();
  t.gemm = style;
  g->set_tuning(t);
  r = build_residuals(*g, rows, width);
  return g;
}

TEST_CASE("graph: an output is written over its residual only where the residual dies there") {
  const int rows = 37, width = 40;  // 40 columns: a tail past the 16-wide vectors
  const auto xv = test::random_vector(size_t(rows) * width, 9);
  for (KernelStyle style : {KernelStyle::CPU, KernelStyle::Tiled}) {
    CAPTURE(style_name(style));
    ResidualGraph r, p;
    auto g = residual_graph(style, true, rows, width, r);
    CHECK(g->plan().residual_aliases == 2);  // planned before compile(), as fit checks do
    test::run_graph(*g, {{r.x, xv}});
    // y1 over b, y2 over b too (through y1); z keeps its own bytes (c is read later), u too (x is
    // an input, which a replay must find unchanged).
    CHECK(g->memory_plan().residual_aliases == 2);
    CHECK(g->desc(r.y1).view_of == r.b);
    CHECK(g->desc(r.y2).view_of == r.b);
    CHECK(g->desc(r.z).view_of == kNoTensor);
    CHECK(g->desc(r.u).view_of == kNoTensor);
    const auto first = g->read(r.out);
    g->run();  // a replay recomputes b before y1 overwrites it, and x is intact
    CHECK(g->read(r.out) == first);

    // Without reuse nothing is aliased, and the same kernels in the same order give the same
    // bits.
    auto plain = residual_graph(style, false, rows, width, p);
    test::run_graph(*plain, {{p.x, xv}});
    CHECK(plain->memory_plan().residual_aliases == 0);
    CHECK(plain->read(p.out) == first);
  }

  // And against plain loops (double, end to end from x): u after the two in-place adds.
  auto w_of = [&](unsigned seed) {
    return test::random_vector(size_t(width) * width, seed, -0.3f, 0.3f);
  };
  auto b_of = [&](unsigned seed) { return test::random_vector(width, seed + 1); };
  const std::vector<float> zero(size_t(rows) * width, 0.f);
  const auto a = linear_residual_ref(xv, w_of(11), b_of(11), zero, rows, width, width);
  const auto b = linear_residual_ref(xv, w_of(13), b_of(13), zero, rows, width, width);
  const auto y1 = linear_residual_ref(a, w_of(17), b_of(17), b, rows, width, width);
  const auto y2 = linear_residual_ref(a, w_of(19), b_of(19), y1, rows, width, width);
  const auto u = linear_residual_ref(y2, w_of(23), b_of(23), xv, rows, width, width);
  ResidualGraph q;
  auto check = residual_graph(KernelStyle::CPU, true, rows, width, q);
  check->mark_output(q.u);  // kept to the end: read after the run
  test::run_graph(*check, {{q.x, xv}});
  test::check_close(check->read(q.u), u, 1e-4, 1e-4, "y2 and u after two in-place residual adds");
}

TEST_CASE("graph: a plan made before the graph is complete is undone by a later node") {
  const int rows = 21, width = 32;
  const auto xv = test::random_vector(size_t(rows) * width, 19);
  std::vector<float> results[2];
  for (bool reuse : {true, false}) {
    ResidualGraph r;
    auto g = residual_graph(KernelStyle::CPU, reuse, rows, width, r);
    CHECK(g->plan().residual_aliases == (reuse ? 2 : 0));
    // b is read once more, after y1: y1 may no longer be written over it (y2 still over y1).
    const TensorId late = ops::add(*g, "late", r.b, r.out);
    g->mark_output(late);
    test::run_graph(*g, {{r.x, xv}});
    CHECK(g->memory_plan().residual_aliases == (reuse ? 1 : 0));
    CHECK(g->desc(r.y1).view_of == kNoTensor);
    CHECK(g->desc(r.y2).view_of == (reuse ? r.y1 : kNoTensor));
    results[reuse] = g->read(late);
  }
  CHECK(results[1] == results[0]);
}

TEST_CASE("graph: convolutions write over a dying residual, directly and by Winograd") {
  const int H = 13, W = 17, C = 20;  // 20 channels: a tail past the 16-wide vectors
  const auto xv = test::random_vector(size_t(H) * W * C, 3);
  const auto wv = test::random_vector(size_t(C) * C * 9, 4, -0.2f, 0.2f);
  const auto bv = test::random_vector(C, 5);
  for (KernelStyle style : {KernelStyle::CPU, KernelStyle::Tiled})
    for (int winograd : {0, 4}) {
      if (winograd && style != KernelStyle::CPU) continue;  // Winograd is CPU-style only
      CAPTURE(style_name(style));
      CAPTURE(winograd);
      std::vector<float> results[2];
      for (bool reuse : {true, false}) {
        GraphOptions o = test::graph_options();
        o.reuse_memory = reuse;
        Graph g(test::device(), o);
        Tuning t = g.tuning();
        t.conv = style;
        t.conv_winograd = winograd;
        g.set_tuning(t);
        const TensorId x = g.input("x", Shape{1, H, W, C});
        const auto w = ops::upload_conv2d(g, "w", wv, bv, C, C, 3, 1, 1);
        const TensorId a = ops::conv2d(g, "a", x, w, 1, 1);
        const TensorId b = ops::conv2d(g, "b", x, w, 1, 1);
        ops::ConvEpilogue e;
        e.residual = b;
        const TensorId y = ops::conv2d(g, "y", a, w, 1, 1, e);  // b dies here
        const TensorId out = ops::add(g, "out", y, a);          // y is no output itself
        g.mark_output(out);
        test::run_graph(g, {{x, xv}});
        CHECK(g.memory_plan().residual_aliases == (reuse ? 1 : 0));
        CHECK(g.nodes().at(2).name == "y");
        CHECK(g.nodes().at(2).family == (winograd ? "winograd" : "conv2d"));
        results[reuse] = g.read(out);
      }
      CHECK(results[1] == results[0]);
    }
}

TEST_CASE("graph: per-node and per-family timings come from events") {
  Graph g(test::device(), test::graph_options());
  const Chain c = build_chain(g);
  test::run_graph(g, {{c.x, test::random_vector(9 * 11 * 40, 8)}});
  const auto nodes = g.node_timings();
  CHECK(nodes.size() == g.nodes().size());
  const auto fams = g.family_timings();
  int launches = 0;
  for (const auto& f : fams) {
    CHECK(f.ms >= 0);
    launches += f.launches;
  }
  CHECK(launches == static_cast<int>(g.nodes().size()));
}

TEST_CASE("graph: misuse is reported, not crashed on") {
  Graph g(test::device(), test::graph_options());
  const TensorId x = g.input("x", Shape{1, 2, 2, 4});
  CHECK_THROWS_AS(g.read(x), Error);  // before compile
  CHECK_THROWS_AS(g.tensor("bad", Shape{1, 0, 2, 2}), Error);
  CHECK_THROWS_AS(ops::add(g, "add", x, g.input("y", Shape{1, 2, 2, 5})), Error);
  g.compile();
  CHECK_THROWS_AS(g.write(x, std::vector<float>(3)), Error);
}

TEST_CASE("program cache: a second cache on the same folder builds nothing") {
  const fs::path dir =
      fs::temp_directory_path() / ("waft-cache-test-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  auto dev = test::device();
  {
    ProgramCache cache(*dev, dir.string());
    cache.get("eltwise", "-DWAFT_CACHE_TEST=1");
    CHECK(cache.stats().builds == 1);
    cache.get("eltwise", "-DWAFT_CACHE_TEST=1");
    CHECK(cache.stats().memory_hits == 1);
  }
  {
    ProgramCache cache(*dev, dir.string());
    const cl::Program& p = cache.get("eltwise", "-DWAFT_CACHE_TEST=1");
    CHECK(cache.stats().builds == 0);
    CHECK(cache.stats().disk_hits == 1);
    cl::Kernel k(p, "add_cpu");  // the loaded binary is usable
    MESSAGE("program cache folder " << dir.string() << ": second cache loaded from disk");
  }
  fs::remove_all(dir);
}

TEST_CASE("program cache: a build failure carries the build log") {
  const fs::path dir =
      fs::temp_directory_path() / ("waft-broken-kernels-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  std::ofstream(dir / "common.cl") << "\n";
  std::ofstream(dir / "broken.cl")
      << "__kernel void k(__global float* x) { x[0] = undefined_name; }\n";
  std::string what;
  {
    const test::ScopedEnv kernels("WAFT_KERNELS_DIR", dir.c_str());
    ProgramCache cache(*test::device(), "");
    try {
      cache.get("broken");
    } catch (const Error& e) {
      what = e.what();
    }
  }
  fs::remove_all(dir);
  CHECK(what.find("kernels/broken.cl") != std::string::npos);
  CHECK(what.find("CL_BUILD_PROGRAM_FAILURE") != std::string::npos);
  CHECK(what.find("undefined_name") != std::string::npos);  // the compiler's message is there
}

TEST_CASE("graph: a constant pool shares weight buffers between graphs of different sizes") {
  auto pool = std::make_shared<ConstantPool>();
  GraphOptions o;
  o.constants = pool;
  const auto wv = test::random_vector(16 * 24, 31);
  std::vector<std::vector<float>> outs;
  size_t bytes_after_first = 0;
  for (int rows : {5, 9}) {
    Graph g(test::device(), o);
    const TensorId x = g.input("x", Shape{1, 1, rows, 24});
    const auto w = ops::upload_linear(g, "fc", wv, {}, 16, 24);
    const TensorId y = ops::linear(g, "fc", x, w);
    g.mark_output(y);
    test::run_graph(g, {{x, std::vector<float>(size_t(rows) * 24, 1.f)}});
    outs.push_back(g.read(y));
    if (!bytes_after_first) bytes_after_first = pool->bytes();
  }
  CHECK(bytes_after_first > 0);
  CHECK(pool->bytes() == bytes_after_first);  // the second graph uploaded nothing
  // Every row of x is ones: each output row is the column sums of W^T, the same in both graphs.
  for (int j = 0; j < 16; ++j) CHECK(outs[0][j] == outs[1][16 * 8 + j]);
}

TEST_CASE("graph: a lazy constant is made once per pool, and every time without one") {
  auto pool = std::make_shared<ConstantPool>();
  GraphOptions shared;
  shared.constants = pool;
  int made = 0;
  auto make = [&] {
    ++made;
    return std::vector<float>{1.f, 2.f, 3.f};
  };
  for (int k = 0; k < 3; ++k) {
    Graph g(test::device(), shared);
    const TensorId c = g.constant("c", Shape{1, 1, 1, 3}, make, DType::F32);
    g.compile();
    CHECK(g.read(c) == std::vector<float>{1.f, 2.f, 3.f});
  }
  CHECK(made == 1);
  for (int k = 0; k < 2; ++k) {
    Graph g(test::device());
    g.constant("c", Shape{1, 1, 1, 3}, make, DType::F32);
  }
  CHECK(made == 3);
  Graph g(test::device());
  CHECK_THROWS_WITH_AS(g.constant("c", Shape{1, 1, 1, 4}, make, DType::F32),
                       doctest::Contains("'c' has 3 values for shape"), Error);
}

TEST_CASE("graph: views reshape and slice batches, and keep their base alive") {
  Graph g(test::device(), test::graph_options());
  const Shape s{2, 3, 4, 8};  // one image = 96 floats = 384 bytes, a multiple of PoCL's alignment
  const TensorId x = g.input("x", s);
  const TensorId a = ops::gelu(g, "a", x);
  const TensorId flat = g.view("a.flat", a, Shape{1, 1, 1, 192});
  // Unrelated work in between: without the view's use at the end, the planner could give a's
  // bytes to these.
  TensorId t = ops::silu(g, "t0", x);
  for (int i = 1; i < 4; ++i) t = ops::silu(g, "t" + std::to_string(i), t);
  const TensorId late = ops::unary(g, "late", flat, ops::Act::None, 2.f, 0.f);
  const TensorId second = g.view("x.b1", x, Shape{1, 3, 4, 8}, 96 * sizeof(float));
  const TensorId sec = ops::unary(g, "sec", second, ops::Act::None, -1.f, 0.f);
  g.mark_output(late);
  g.mark_output(sec);
  g.mark_output(t);
  const auto xv = test::random_vector(s.numel(), 41, -2.f, 2.f);
  test::run_graph(g, {{x, xv}});
  std::vector<float> want_late(192), want_sec(96);
  for (size_t i = 0; i < 192; ++i)
    want_late[i] = float(2.0 * 0.5 * xv[i] * (1 + std::erf(xv[i] / std::sqrt(2.0))));
  for (size_t i = 0; i < 96; ++i) want_sec[i] = -xv[96 + i];
  test::check_close(g.read(late), want_late, 1e-6, 1e-5, "view reshape");
  test::check_close(g.read(sec), want_sec, 0, 0, "view batch slice");
  CHECK_THROWS_AS(g.view("bad", x, Shape{1, 1, 1, 193}), Error);
}
