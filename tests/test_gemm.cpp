// kernels/gemm.cl (both variants) against an Eigen reference computed in double.
#include <Eigen/Dense>
#include <cmath>
#include <nlohmann/json.hpp>

#include "host/device.hpp"
#include "host/ops/gemm.hpp"
#include "host/tuning.hpp"
#include "host/tuning_db.hpp"
#include "tests/harness.hpp"

using namespace waft;

namespace {

struct Case {
  int m, k, n;
  ops::Act act;
  bool bias, scale, residual;
};

double act_ref(double v, ops::Act a) {
  if (a == ops::Act::Gelu) return 0.5 * v * (1 + std::erf(v / std::sqrt(2.0)));
  if (a == ops::Act::Silu) return v / (1 + std::exp(-v));
  return v;
}

// A kernel configuration under test: the style and, for the CPU style, the micro-tile.
// row_chunk: Tuning::gemm_row_chunk_bytes (-1: the device's; 1: the smallest chunks, one
// work-group of row blocks each, so that small shapes run several chunks and a partial last one).
struct Variant {
  KernelStyle style;
  int rows = 8, col_vectors = 2;
  long row_chunk = -1;
  std::string label() const {
    if (style != KernelStyle::CPU) return "tiled";
    return "cpu" + std::to_string(rows) + "x" + std::to_string(16 * col_vectors) +
           (row_chunk >= 0 ? " chunk " + std::to_string(row_chunk) : "");
  }
};

const Variant kVariants[] = {{KernelStyle::CPU, 8, 2},    {KernelStyle::CPU, 6, 1},
                             {KernelStyle::CPU, 3, 2},    {KernelStyle::CPU, 6, 1, 1},
                             {KernelStyle::CPU, 8, 2, 0}, {KernelStyle::Tiled}};

// Every CPU micro-tile the tuner may pick, on 512-bit and on 256-bit devices.
// Each with the device's row chunks and with the smallest ones.
std::vector<Variant> tuner_candidates() {
  std::vector<Variant> out;
  for (const GemmTile& c : test::gemm_tuner_tiles())
    for (long chunk : {-1L, 1L}) out.push_back({KernelStyle::CPU, c.rows, c.col_vectors, chunk});
  return out;
}

void set_variant(Graph& g, const Variant& v) {
  Tuning t = g.tuning();
  t.gemm = v.style;
  t.gemm_cpu_rows = v.rows;
  t.gemm_cpu_col_vectors = v.col_vectors;
  if (v.row_chunk >= 0) t.gemm_row_chunk_bytes = size_t(v.row_chunk);
  g.set_tuning(t);
}

void run_case(const Case& c, const Variant& variant) {
  if (test::skip_large(double(c.m) * c.k * c.n,
                       "gemm " + variant.label() + " " + std::to_string(c.m) + "x" +
                           std::to_string(c.k) + "x" + std::to_string(c.n),
                       variant.style == KernelStyle::Tiled))
    return;
  Graph g(test::device(), test::graph_options());
  set_variant(g, variant);
  const auto xv = test::random_vector(size_t(c.m) * c.k, 11);
  const auto wv = test::random_vector(size_t(c.n) * c.k, 12);  // PyTorch [out, in]
  const auto bv = test::random_vector(c.n, 13);
  const auto sv = test::random_vector(c.n, 14, 0.1f, 2.f);
  const auto rv = test::random_vector(size_t(c.m) * c.n, 15);
  const TensorId x = g.input("x", Shape{1, 1, c.m, c.k});
  const ops::LinearWeights w =
      ops::upload_linear(g, "fc", wv, c.bias ? bv : std::vector<float>{}, c.n, c.k, c.act);
  ops::GemmEpilogue e;
  if (c.scale)
    e.scale = g.constant("ls", Shape{1, 1, 1, ops::gemm_ldb(c.n)},
                         ops::pack_channel_vector(sv, c.n), DType::F32);
  TensorId r = kNoTensor;
  if (c.residual) {
    r = g.input("r", Shape{1, 1, c.m, c.n});
    e.residual = r;
  }
  const TensorId y = ops::linear(g, "fc", x, w, e);
  g.mark_output(y);
  std::vector<std::pair<TensorId, std::vector<float>>> in{{x, xv}};
  if (c.residual) in.push_back({r, rv});
  test::run_graph(g, in);

  Eigen::MatrixXd X =
      Eigen::Map<const Eigen::Matrix<float, -1, -1, Eigen::RowMajor>>(xv.data(), c.m, c.k)
          .cast<double>();
  Eigen::MatrixXd W =
      Eigen::Map<const Eigen::Matrix<float, -1, -1, Eigen::RowMajor>>(wv.data(), c.n, c.k)
          .cast<double>();
  Eigen::MatrixXd Y = X * W.transpose();
  std::vector<float> ref(size_t(c.m) * c.n);
  for (int i = 0; i < c.m; ++i)
    for (int j = 0; j < c.n; ++j) {
      double v = Y(i, j) + (c.bias ? bv[j] : 0.0);
      v = act_ref(v, c.act);
      if (c.scale) v *= sv[j];
      if (c.residual) v += rv[size_t(i) * c.n + j];
      ref[size_t(i) * c.n + j] = float(v);
    }
  // float32 accumulation over K terms of size ~1: error grows ~ sqrt(K) * eps * |terms|.
  const double atol = 2e-6 * std::sqrt(double(c.k)) * 4;
  test::check_close(g.read(y), ref, atol, 1e-5,
                    "gemm " + variant.label() + " " + std::to_string(c.m) + "x" +
                        std::to_string(c.k) + "x" + std::to_string(c.n) + " act" +
                        std::to_string(int(c.act)) + (c.bias ? " bias" : "") +
                        (c.scale ? " scale" : "") + (c.residual ? " res" : ""));
}

}  // namespace

TEST_CASE("gemm: shapes, tails and fused epilogues, both variants") {
  const Case cases[] = {
      {1, 1, 1, ops::Act::None, false, false, false},
      {8, 32, 32, ops::Act::None, true, false, false},
      {13, 7, 5, ops::Act::Gelu, true, false, false},
      {37, 48, 36, ops::Act::Silu, true, false, true},
      {100, 96, 41, ops::Act::None, true, true, true},
      {67, 384, 48, ops::Act::Gelu, true, true, false},
      {129, 64, 100, ops::Act::None, false, true, true},
  };
  for (const Variant& v : kVariants)
    for (const Case& c : cases) run_case(c, v);
}

TEST_CASE("gemm: every micro-tile the tuner may pick") {
  // Row and column tails for every tile (m not a multiple of 8 or 12, n of 16, 32, 48 or 64),
  // and each epilogue once.
  const Case cases[] = {
      {37, 48, 130, ops::Act::Gelu, true, false, true},
      {25, 20, 48, ops::Act::None, true, true, false},
      {50, 33, 64, ops::Act::Silu, false, false, true},
  };
  for (const Variant& v : tuner_candidates())
    for (const Case& c : cases) run_case(c, v);
  // Rows enough for several chunks of the smallest size with every tile (12-row blocks, 32 of
  // them a work-group when one column panel: N = 16), and 5 panels (N = 70) against 1.
  if (!test::small_shapes())
    for (const Variant& v : tuner_candidates())
      if (v.row_chunk == 1)
        for (const Case& c : {Case{401, 24, 70, ops::Act::Gelu, true, false, true},
                              Case{401, 24, 16, ops::Act::None, true, true, false}})
          run_case(c, v);
}

TEST_CASE("gemm: row chunks split the rows into a third grid dimension") {
  // The chunked launch is what the chunk variants above test: 1,000 rows in chunks of one
  // work-group of row blocks (8 blocks of 6 rows: 48 rows, the last chunk partial).
  Graph g(test::device(), test::graph_options());
  set_variant(g, {KernelStyle::CPU, 6, 1, 1});
  const TensorId x = g.input("x", Shape{1, 1, 1000, 64});
  const auto w = ops::upload_linear(g, "fc", test::random_vector(64 * 64, 31), {}, 64, 64);
  ops::linear(g, "fc", x, w);
  const NodeDesc& n = g.nodes().back();
  REQUIRE(n.global.size() == 3);
  CHECK(n.global[0] == 8);
  CHECK(n.global[2] == size_t((167 + 7) / 8));  // ceil(1000 / 6) = 167 row blocks
  // With chunks off the grid is two-dimensional.
  Graph h(test::device(), test::graph_options());
  set_variant(h, {KernelStyle::CPU, 6, 1, 0});
  ops::linear(h, "fc", h.input("x", Shape{1, 1, 1000, 64}),
              ops::upload_linear(h, "fc", test::random_vector(64 * 64, 31), {}, 64, 64));
  CHECK(h.nodes().back().global.size() == 2);
}

TEST_CASE("gemm: heuristic tiles fit the register file and pad little") {
  Tuning t;
  t.native_float_width = 16;
  CHECK(t.gemm_cpu_heuristic(48) == GemmTile{8, 3});   // 48 columns: one 48-wide block
  CHECK(t.gemm_cpu_heuristic(384) == GemmTile{8, 2});  // multiples of 32: 8 x 32
  CHECK(t.gemm_cpu_heuristic(1152) == GemmTile{8, 2});
  for (const GemmTile& c : t.gemm_cpu_candidates())  // accumulators + weights + broadcast
    CHECK(c.rows * c.col_vectors + c.col_vectors + 1 <= 32);
  t.native_float_width = 8;
  CHECK(t.gemm_cpu_heuristic(48) == GemmTile{6, 1});
  for (const GemmTile& c : t.gemm_cpu_candidates())  // two ymm registers per float16
    CHECK(2 * (c.rows * c.col_vectors + c.col_vectors) + 1 <= 17);
}

TEST_CASE("gemm: writes into a channel slice and reads a channel slice") {
  // out[:, 5:5+12] = x[:, 3:3+10] W ; the rest of out keeps its values (concat without copies).
  for (const Variant& v : kVariants) {
    Graph g(test::device(), test::graph_options());
    set_variant(g, v);
    const int m = 19, cx = 20, k = 10, n = 12, co = 30;
    const auto xv = test::random_vector(size_t(m) * cx, 21);
    const auto wv = test::random_vector(size_t(n) * k, 22);
    const auto ov = test::random_vector(size_t(m) * co, 23);
    const TensorId x = g.input("x", Shape{1, m, 1, cx});
    const TensorId out = g.input("out", Shape{1, m, 1, co});
    g.mark_output(out);
    const auto w = ops::upload_linear(g, "fc", wv, {}, n, k);
    ops::gemm_into(g, "fc", x, 3, w, out, 5);
    test::run_graph(g, {{x, xv}, {out, ov}});
    std::vector<float> ref = ov;
    for (int i = 0; i < m; ++i)
      for (int j = 0; j < n; ++j) {
        double acc = 0;
        for (int q = 0; q < k; ++q)
          acc += double(xv[size_t(i) * cx + 3 + q]) * wv[size_t(j) * k + q];
        ref[size_t(i) * co + 5 + j] = float(acc);
      }
    test::check_close(g.read(out), ref, 1e-5, 1e-5, "gemm slice " + v.label());
  }
}

namespace {
// Two compiled GEMM graphs as tuner candidates: 16 rows, and 16,384 (1,024 with
// WAFT_TEST_SMALL), so the second does 1024x (64x) the first's work.
std::vector<std::unique_ptr<Graph>> small_and_big_gemms() {
  std::vector<std::unique_ptr<Graph>> graphs;
  const int big = test::small_shapes() ? 1024 : 16384;
  for (const int m : {16, big}) {
    auto g = std::make_unique<Graph>(test::device(), test::graph_options());
    const int n = test::small_shapes() ? 16 : 32, k = n;
    const TensorId x = g->input("x", Shape{1, 1, m, k});
    const auto lw = ops::upload_linear(*g, "race", test::random_vector(size_t(n) * k, 1),
                                       test::random_vector(n, 2), n, k);
    g->mark_output(ops::linear(*g, "race", x, lw));
    g->compile();
    g->write(x, test::random_vector(size_t(m) * k, 3));
    graphs.push_back(std::move(g));
  }
  return graphs;
}
}  // namespace

// The tuners' timer (host/ops/op_util.hpp): candidates timed in interleaved rounds. One figure
// per candidate, each a device time of a real run (finite, positive), the one left behind after
// two rounds included; a candidate with 1024x the work (16M multiply-adds, where launch costs
// no longer count) cannot come out faster. Under the simulator (small shapes) 64x, unordered.
TEST_CASE("gemm: the tuners' interleaved race gives every candidate its fastest run") {
  const std::vector<std::unique_ptr<Graph>> graphs = small_and_big_gemms();
  const std::vector<double> ms = ops::tuner_race_ms(graphs, 3, 5, 0);
  REQUIRE(ms.size() == 2);
  for (const double v : ms) {
    CHECK(std::isfinite(v));
    CHECK(v > 0);
  }
  if (!test::small_shapes()) CHECK(ms[0] < ms[1]);
}

TEST_CASE("gemm: a tuner's pick other than the heuristic is confirmed by running both again") {
  std::vector<std::unique_ptr<Graph>> small_big = small_and_big_gemms();
  // The race left the heuristic (the small GEMM) with a figure inflated by other load, 1e6 ms:
  // the slow candidate is picked, then the confirmation runs the heuristic again.
  std::vector<double> ms = {1e6, ops::tuner_run_ms(*small_big[1])};
  const size_t pick = ops::tuner_confirmed_pick(small_big, ms, 0.95);
  CHECK(ms[0] < 1e6);  // measured again
  if (!test::small_shapes()) CHECK(pick == 0);
  // A pick that is faster stands: the big GEMM as the heuristic, the small one as the candidate.
  std::swap(small_big[0], small_big[1]);
  ms = {ops::tuner_run_ms(*small_big[0]), ops::tuner_run_ms(*small_big[1])};
  const size_t faster = ops::tuner_confirmed_pick(small_big, ms, 0.95);
  if (!test::small_shapes()) CHECK(faster == 1);
  // No candidate beats the heuristic: nothing is run again.
  std::vector<double> fixed = {1.0, 2.0};
  CHECK(ops::tuner_confirmed_pick(small_big, fixed, 0.95) == 0);
  CHECK(fixed == std::vector<double>{1.0, 2.0});
}

TEST_CASE("gemm: the tuners' pick keeps the heuristic unless a candidate beats it by the margin") {
  // Figures as tuner_race_ms returns them, the heuristic's first.
  CHECK(ops::tuner_pick({10.0}, 0.95) == 0);
  CHECK(ops::tuner_pick({10.0, 9.6}, 0.95) == 0);  // 4 % faster: within the margin, noise
  CHECK(ops::tuner_pick({10.0, 9.4}, 0.95) == 1);  // 6 % faster
  CHECK(ops::tuner_pick({10.0, 12.0, 9.0, 9.4}, 0.95) == 2);  // the fastest, not the first
  CHECK(ops::tuner_pick({10.0, 8.5, 9.4}, 0.9) == 1);
  CHECK(ops::tuner_pick({10.0, 9.4}, 0.9) == 0);
}

TEST_CASE("gemm: derived weights upload once per pool and compute as the eager upload") {
  auto pool = std::make_shared<ConstantPool>();
  GraphOptions o = test::graph_options();
  o.constants = pool;
  const int in = 20, out = 24, rows = 7;
  const auto wv = test::random_vector(size_t(out) * in, 91);
  const auto bv = test::random_vector(size_t(out), 92);
  const auto xv = test::random_vector(size_t(rows) * in, 93);
  int made = 0;
  std::vector<float> lazy;
  for (int k = 0; k < 2; ++k) {
    Graph g(test::device(), o);
    const TensorId x = g.input("x", Shape{1, 1, rows, in});
    const auto w = ops::upload_linear(
        g, "fc",
        [&](std::vector<float>& w_out_in, std::vector<float>& bias) {
          ++made;
          w_out_in = wv;
          bias = bv;
        },
        true, out, in);
    const TensorId y = ops::linear(g, "fc", x, w);
    g.mark_output(y);
    test::run_graph(g, {{x, xv}});
    lazy = g.read(y);
  }
  CHECK(made == 1);
  Graph g(test::device(), test::graph_options());
  const TensorId x = g.input("x", Shape{1, 1, rows, in});
  const TensorId y = ops::linear(g, "fc", x, ops::upload_linear(g, "fc", wv, bv, out, in));
  g.mark_output(y);
  test::run_graph(g, {{x, xv}});
  CHECK(g.read(y) == lazy);
  Graph bad(test::device(), test::graph_options());
  CHECK_THROWS_WITH_AS(ops::upload_linear(
                           bad, "fc",
                           [&](std::vector<float>& w_out_in, std::vector<float>& bias) {
                             w_out_in = wv;
                             bias.clear();
                           },
                           true, out, in),
                       doctest::Contains("upload_linear 'fc': derived weight"), Error);
}

TEST_CASE("gemm tuning: a GELU layer takes the tile tuned with its GELU, a bias-only one its own") {
  // The tuner times each key's GEMM with the key's epilogue (host/ops/gemm.cpp): a 48 x 48 GELU
  // GEMM and a bias-only one of the same shape are different kernels, so upload_linear must ask
  // for the choice of the activation the layer applies. Two different tiles are stored under
  // the two keys in a memory-only database; each upload must take its own.
  CHECK(ops::gemm_tuning_key(48, 48) == "n=48 k=48");
  CHECK(ops::gemm_tuning_key(48, 48, ops::Act::Gelu) == "n=48 k=48 gelu");
  CHECK(ops::gemm_tuning_key(1536, 384, ops::Act::Silu) == "n=1536 k=384 silu");
  if (tune_mode() == TuneMode::Off) {
    MESSAGE("WAFT_TUNE=off: the heuristic serves both; nothing to route");
    return;
  }
  auto dev = test::device_with_memory_tuning();
  if (dev->tuning().gemm != KernelStyle::CPU) {
    MESSAGE("the device runs the tiled GEMM: no CPU micro-tile to choose");
    return;
  }
  const Tuning& tu = dev->tuning();
  const std::vector<GemmTile> tiles = tu.gemm_cpu_candidates();
  REQUIRE(tiles.size() >= 2);
  const GemmTile plain = tiles.front(), gelu = tiles.back();
  REQUIRE_FALSE(plain == gelu);
  const auto entry = [&](const GemmTile& t, const std::string& key) {
    return nlohmann::json{{"rows", t.rows},
                          {"col_vectors", t.col_vectors},
                          {"heuristic", tu.heuristic_name("gemm", key)}};
  };
  const std::string plain_key = ops::gemm_tuning_key(48, 48),
                    gelu_key = ops::gemm_tuning_key(48, 48, ops::Act::Gelu);
  dev->tuning_db().store("gemm", plain_key, entry(plain, plain_key));
  dev->tuning_db().store("gemm", gelu_key, entry(gelu, gelu_key));
  Graph g(dev);
  const auto w = test::random_vector(48 * 48, 3), b = test::random_vector(48, 4);
  const ops::LinearWeights lg = ops::upload_linear(g, "fc_gelu", w, b, 48, 48, ops::Act::Gelu);
  const ops::LinearWeights lp = ops::upload_linear(g, "fc_plain", w, b, 48, 48);
  CHECK(lg.tile == gelu);
  CHECK(lg.panel == 16 * gelu.col_vectors);
  CHECK(lp.tile == plain);
  CHECK(lp.panel == 16 * plain.col_vectors);
}

TEST_CASE("gemm: row chunks of equal size, not full ones and a short last one") {
  // 6-row blocks and one 16-column panel for each of the N = 64 / 16 = 4 panels of a work-group
  // (8 row blocks a group): 380 rows are 64 blocks. At most 48 blocks a chunk: two chunks of 32
  // (PoCL deals each of two threads half the work-groups, and a chunk of 48 and one of 16 left
  // one thread three quarters of the work).
  Graph g(test::device(), test::graph_options());
  const long block_bytes = 6L * 64 * long(g.storage_bytes());
  const Variant v{KernelStyle::CPU, 6, 1, 48 * block_bytes};
  set_variant(g, v);
  ops::linear(g, "fc", g.input("x", Shape{1, 1, 380, 64}),
              ops::upload_linear(g, "fc", test::random_vector(64 * 64, 31), {}, 64, 64));
  const NodeDesc& n = g.nodes().back();
  REQUIRE(n.global.size() == 3);
  CHECK(n.global[0] == 32);
  CHECK(n.global[2] == 2);
  // And its results, every row (the second chunk's last block is partial: 380 = 63 * 6 + 2).
  run_case({380, 64, 64, ops::Act::Gelu, true, false, true}, v);
}
