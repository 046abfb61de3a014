// kernels/attention.cl (both variants) against a double-precision reference that materialises
// the scores and runs a plain max-subtracted softmax.
#include <algorithm>
#include <cmath>

#include "host/ops/attention.hpp"
#include "host/ops/gemm.hpp"
#include "tests/harness.hpp"

using namespace waft;

namespace {

std::vector<float> attention_ref(const std::vector<float>& qkv, int B, int T, int D) {
  const int heads = D / 64, ld = 3 * D;
  std::vector<float> out(size_t(B) * T * D);
  std::vector<double> s(T);
  for (int b = 0; b < B; ++b)
    for (int h = 0; h < heads; ++h)
      for (int i = 0; i < T; ++i) {
        const float* q = &qkv[(size_t(b) * T + i) * ld + h * 64];
        double mx = -INFINITY;
        for (int j = 0; j < T; ++j) {
          const float* k = &qkv[(size_t(b) * T + j) * ld + D + h * 64];
          double acc = 0;
          for (int d = 0; d < 64; ++d) acc += double(q[d]) * k[d];
          s[j] = acc / 8;
          mx = std::max(mx, s[j]);
        }
        double sum = 0;
        for (int j = 0; j < T; ++j) sum += (s[j] = std::exp(s[j] - mx));
        for (int d = 0; d < 64; ++d) {
          double acc = 0;
          for (int j = 0; j < T; ++j)
            acc += s[j] * qkv[(size_t(b) * T + j) * ld + 2 * D + h * 64 + d];
          out[(size_t(b) * T + i) * D + h * 64 + d] = float(acc / sum);
        }
      }
  return out;
}

struct Case {
  int b, t, d;
  float range;  // inputs uniform in [-range, range): 4 makes the softmax peaky (scores ~ +-20)
  int bq = 0, bk = 0;  // tiled block sizes; 0 keeps the tuning's
  int rows = 1;        // tokens laid out as a [rows, t / rows] map (same memory as [1, t])
};

void run_case(const Case& c, KernelStyle style, int cpu_queries = 4, int cpu_key_vectors = 1) {
  if (test::skip_large(2.0 * c.b * c.t * c.t * c.d,
                       std::string("attention ") + style_name(style) + " T=" + std::to_string(c.t) +
                           " D=" + std::to_string(c.d),
                       style == KernelStyle::Tiled))
    return;
  Graph g(test::device(), test::graph_options());
  Tuning t = g.tuning();
  t.attention = style;
  t.attn_cpu_queries = cpu_queries;
  t.attn_cpu_key_vectors = cpu_key_vectors;
  if (c.bq) t.attn_block_q = c.bq;
  if (c.bk) t.attn_block_k = c.bk;
  g.set_tuning(t);
  const TensorId qkv = g.input("qkv", Shape{c.b, c.rows, c.t / c.rows, 3 * c.d});
  if (style == KernelStyle::Tiled) {
    // Blocks this device cannot take (BK=64 with 16 KiB of local memory: Oclgrind
    // --local-mem-size 16384) are refused by name when the graph is built.
    const std::string misfit = tiled_attention_misfit(t, g.device().info());
    if (!misfit.empty()) {
      CHECK_THROWS_WITH_AS(ops::attention(g, "attn", qkv), doctest::Contains(misfit.c_str()),
                           Error);
      MESSAGE("attention tiled BQ=" << t.attn_block_q << " BK=" << t.attn_block_k
                                    << " refused on this device: " << misfit);
      return;
    }
  }
  const TensorId y = ops::attention(g, "attn", qkv);
  g.mark_output(y);
  const auto xv =
      test::random_vector(size_t(c.b) * c.t * 3 * c.d, 400 + c.t + c.d, -c.range, c.range);
  test::run_graph(g, {{qkv, xv}});
  const auto ref = attention_ref(xv, c.b, c.t, c.d);
  // Outputs are convex combinations of v (|v| < range). The float32 scores carry an error
  // ~ 64 * ulp * range^2, which moves each probability by that much relative, times |v|: the
  // error grows as range^3 (about 1e-7 at range 1, 1.3e-5 at range 4).
  const double atol = 1e-6 * c.range * c.range * c.range;
  std::string label = std::string("attention ") + style_name(style) + " B=" + std::to_string(c.b) +
                      " T=" + std::to_string(c.t) + " D=" + std::to_string(c.d) +
                      " range=" + std::to_string(int(c.range));
  if (c.rows > 1) label += " as " + g.shape(qkv).str();
  if (style == KernelStyle::Tiled)
    label += " BQ=" + std::to_string(t.attn_block_q) + " BK=" + std::to_string(t.attn_block_k);
  test::check_close(g.read(y), ref, atol, 1e-5, label);
}

// {1, 39, 64, 1}: two CPU work-items of 24 queries, the second partial (small enough for the
// Oclgrind run).
const Case kCases[] = {
    {1, 1, 64, 1},  {2, 37, 128, 1},  {1, 130, 384, 1},         {1, 257, 64, 1},
    {2, 19, 64, 4}, {1, 300, 128, 4}, {2, 35, 192, 1, 0, 0, 5}, {1, 39, 64, 1},
};

}  // namespace

TEST_CASE("attention: CPU-style variant, every blocking the tuner may pick") {
  std::vector<std::pair<int, int>> blockings;
  for (int width : {16, 8}) {
    Tuning t;
    t.native_float_width = width;
    for (const auto& c : t.attn_cpu_candidates())
      if (std::find(blockings.begin(), blockings.end(), c) == blockings.end())
        blockings.push_back(c);
  }
  for (const auto& [qb, kv] : blockings) {
    CAPTURE(qb);
    CAPTURE(kv);
    CHECK(ops::valid_attention_cpu_blocking(qb, kv));
    for (const Case& c : kCases) run_case(c, KernelStyle::CPU, qb, kv);
    // Several key blocks (KB = 3072 / QB keys: 256 to 768); the second case (range 4) peaky, so
    // that the running maxima move between blocks.
    run_case({1, 1025, 64, 1}, KernelStyle::CPU, qb, kv);
    run_case({1, 1025, 64, 4}, KernelStyle::CPU, qb, kv);
  }
}

TEST_CASE("attention: the heuristic blocking is a candidate and fits the register file") {
  for (int width : {16, 8}) {
    CAPTURE(width);
    Tuning t;
    t.native_float_width = width;
    const auto candidates = t.attn_cpu_candidates();
    const auto h = t.attn_cpu_heuristic();
    CHECK(std::find(candidates.begin(), candidates.end(), h) != candidates.end());
    CHECK(ops::valid_attention_cpu_blocking(h.first, h.second));
    // QB * KV float16 accumulators + KV key vectors + one broadcast, in registers of `width`
    // floats: 32 zmm on AVX-512, 16 ymm (two a float16) on AVX2.
    const int regs = width >= 16 ? 1 : 2, file = width >= 16 ? 32 : 16;
    CHECK((h.first * h.second + h.second) * regs + 1 <= file);
  }
}

// ops::qkv_attention: the fused projection (whose CPU-style epilogue packs the keys and values
// for attention_cpu) and the attention, against the projection in double and attention_ref.
// Every GEMM micro-tile the tuner may pick (column panels of 16 to 64: 48 straddles heads) and
// both key steps (keys padded to 16 or 32), T a multiple of neither; and the tiled variants.
TEST_CASE("attention: qkv_attention, the projection writing packed keys and values") {
  struct QkvCase {
    int b, t, d;
  };
  // WAFT_TEST_SMALL (the Oclgrind stage): one tile per column-panel width and two shapes.
  const bool small = test::small_shapes();
  // {2, 19, 128}: two samples of two heads, so that the packs' (sample, head) order counts.
  std::vector<QkvCase> cases = {{2, 19, 128}, {1, 37, 192}};
  if (!small) cases.insert(cases.end(), {{2, 19, 64}, {1, 130, 192}, {2, 1, 64}});
  std::vector<GemmTile> tiles;
  for (const GemmTile& c : test::gemm_tuner_tiles()) {
    bool seen = false;
    for (const GemmTile& u : tiles) seen |= small && u.col_vectors == c.col_vectors;
    if (!seen) tiles.push_back(c);
  }
  for (const QkvCase& c : cases) {
    const auto x = test::random_vector(size_t(c.b) * c.t * c.d, 900 + c.t, -1.f, 1.f);
    const float a = 2.f / std::sqrt(float(c.d));  // q, k ~ 0.7: scores of a few units
    const auto w = test::random_vector(size_t(3) * c.d * c.d, 901 + c.d, -a, a);
    const auto bias = test::random_vector(size_t(3) * c.d, 902, -0.5f, 0.5f);
    std::vector<float> qkv(size_t(c.b) * c.t * 3 * c.d);
    for (size_t m = 0; m < size_t(c.b) * c.t; ++m)
      for (int o = 0; o < 3 * c.d; ++o) {
        double acc = bias[o];
        for (int k = 0; k < c.d; ++k) acc += double(x[m * c.d + k]) * w[size_t(o) * c.d + k];
        qkv[m * 3 * c.d + o] = float(acc);
      }
    test::round_to_storage(qkv);  // the device stores q, k and v (half storage: rounded)
    const auto ref = attention_ref(qkv, c.b, c.t, c.d);
    auto run = [&](KernelStyle style, const GemmTile& tile, int key_vectors) {
      Graph g(test::device(), test::graph_options());
      Tuning t = g.tuning();
      t.gemm = t.attention = style;
      t.gemm_cpu_rows = tile.rows;
      t.gemm_cpu_col_vectors = tile.col_vectors;
      t.attn_cpu_queries = 4;
      t.attn_cpu_key_vectors = key_vectors;
      t.gemm_row_chunk_bytes = 1;  // the projection's rows in several chunks (QKV_PACK's rows)
      g.set_tuning(t);
      const TensorId xi = g.input("x", Shape{c.b, 1, c.t, c.d});
      const auto lw = ops::upload_linear(g, "attn.qkv", w, bias, 3 * c.d, c.d);
      const TensorId y = ops::qkv_attention(g, "attn", xi, lw);
      g.mark_output(y);
      // The CPU route is the packing projection, not a fallback through attention_pack.
      bool packing_gemm = false, pack_pass = false;
      for (const NodeDesc& n : g.nodes()) {
        pack_pass |= n.kernel == "attention_pack";
        packing_gemm |= n.name == "attn.qkv" && n.options.find("-DQKV_PACK=1") != std::string::npos;
      }
      CHECK(packing_gemm == (style == KernelStyle::CPU));
      CHECK_FALSE(pack_pass);  // (the tiled attention reads qkv as it is)
      test::run_graph(g, {{xi, x}});
      test::check_close(g.read(y), ref, 2e-6, 1e-5,
                        std::string("qkv_attention ") + style_name(style) +
                            " B=" + std::to_string(c.b) + " T=" + std::to_string(c.t) +
                            " D=" + std::to_string(c.d) + " tile " + tile.str() + " key step " +
                            std::to_string(16 * key_vectors));
    };
    for (const GemmTile& tile : tiles)
      for (int kv : {1, 2}) run(KernelStyle::CPU, tile, kv);
    run(KernelStyle::Tiled, {}, 1);
  }
}

TEST_CASE("attention: tiled variant") {
  for (const Case& c : kCases) run_case(c, KernelStyle::Tiled);
  // Other block sizes; T a multiple of neither.
  run_case({1, 45, 128, 1, 16, 8}, KernelStyle::Tiled);
  run_case({2, 33, 64, 4, 64, 64}, KernelStyle::Tiled);  // one key block, partial query block
}

TEST_CASE("attention: shape errors are reported") {
  Graph g(test::device(), test::graph_options());
  const TensorId qkv = g.input("qkv", Shape{1, 1, 4, 3 * 48});
  CHECK_THROWS_WITH_AS(ops::attention(g, "attn", qkv), doctest::Contains("multiple of 64"), Error);
  // A CPU blocking the kernel is not built for is refused with the rule, before any build.
  Graph g2(test::device(), test::graph_options());
  Tuning t = g2.tuning();
  t.attention = KernelStyle::CPU;
  t.attn_cpu_queries = 5;
  t.attn_cpu_key_vectors = 1;
  g2.set_tuning(t);
  const TensorId qkv2 = g2.input("qkv", Shape{1, 1, 4, 3 * 64});
  CHECK_THROWS_WITH_AS(ops::attention(g2, "attn", qkv2),
                       doctest::Contains(ops::kAttentionCpuBlockingRule), Error);
}

TEST_CASE("attention: the q|k|v projection refuses an activation, on either path") {
  for (const KernelStyle style : {KernelStyle::CPU, KernelStyle::Tiled}) {
    Graph g(test::device(), test::graph_options());
    Tuning t = g.tuning();
    t.gemm = t.attention = style;
    t.gemm_cpu_rows = 6;  // a forced tile: nothing is tuned for the GELU key
    t.gemm_cpu_col_vectors = 1;
    g.set_tuning(t);
    const TensorId x = g.input("x", Shape{1, 1, 4, 64});
    const auto w = ops::upload_linear(g, "attn.qkv", test::random_vector(192 * 64, 1),
                                      test::random_vector(192, 2), 192, 64, ops::Act::Gelu);
    CAPTURE(style_name(style));
    CHECK_THROWS_WITH_AS(ops::qkv_attention(g, "attn", x, w),
                         doctest::Contains("takes no activation"), Error);
  }
}
