// The host graph: memory planning (reuse without overlap), replay, profiling, and the program
// cache (disk hits, build errors carrying the log).
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>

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
