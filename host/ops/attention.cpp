#include "host/ops/attention.hpp"

#include <sstream>
#include <tuple>

namespace waft::ops {

namespace {
constexpr size_t kCpuGroup = 2;  // work-items per work-group (fixed local size; small, so that
                                 // 510 tokens still make 11 groups a head for many cores)
// Queries per attention_cpu work-item, in sub-blocks of the blocking's QB (kernels/attention.cl,
// NQ): each block of keys and values is fetched once for all of them. A multiple of every QB
// the tuner may pick (4, 6, 8, 12).
constexpr int kCpuQueriesPerItem = 24;

// The tuner measures one self-attention of ViT-S size (6 heads of 64, 2040 tokens: the 34 x 60
// token grid of a 544 x 960 input); the choice is kept per device.
constexpr int kTuneTokens = 2040, kTuneDim = 384;
const char* const kTuneKey = kAttentionTuneKey;

// One ViT-S-sized self-attention with this blocking, compiled, its input written.
std::unique_ptr<Graph> attention_graph(const std::shared_ptr<Device>& dev, int qb, int kv) {
  auto g = std::make_unique<Graph>(dev);
  Tuning tu = g->tuning();
  tu.attention = KernelStyle::CPU;
  tu.attn_cpu_queries = qb;
  tu.attn_cpu_key_vectors = kv;
  g->set_tuning(tu);
  const TensorId qkv = g->input("qkv", Shape{1, 1, kTuneTokens, 3 * kTuneDim});
  const TensorId y = attention(*g, "tune", qkv);
  g->mark_output(y);
  g->compile();
  std::vector<float> x(size_t(kTuneTokens) * 3 * kTuneDim);
  for (size_t i = 0; i < x.size(); ++i) x[i] = float(int(i * 7 % 19) - 9) * 0.05f;
  g->write(qkv, x);
  return g;
}

std::pair<int, int> tune_attention_cpu(Graph& g) {
  TuningDb& db = g.device().tuning_db();
  std::lock_guard<std::recursive_mutex> lock(db.measuring());
  const std::pair<int, int> heuristic = g.tuning().attn_cpu_heuristic();
  const std::string heuristic_name = g.tuning().heuristic_name("attention", kTuneKey);
  if (auto v = db.find("attention", kTuneKey, heuristic_name))
    return {v->value("queries", 0), v->value("key_vectors", 0)};
  std::vector<std::pair<int, int>> blockings{heuristic};
  for (const auto& c : g.tuning().attn_cpu_candidates())
    if (c != heuristic) blockings.push_back(c);
  TuningRun run(g, "attention " + std::string(kTuneKey), blockings.size(),
                "attention (" + std::to_string(kTuneTokens) + " tokens, 6 heads)");
  if (!run.granted()) return heuristic;
  std::vector<std::unique_ptr<Graph>> graphs;
  for (const auto& c : blockings)
    graphs.push_back(attention_graph(g.device_ptr(), c.first, c.second));
  std::vector<double> ms = tuner_race_ms(graphs, 3, 3, 0);
  // 10 %, not kTuneMargin: 4x32 measured 3-5 % faster alone and ran 28 % slower in the
  // network (DAv2S-4, 544x960, 2026-12-15), where keys and values come cold from memory.
  const size_t best = tuner_confirmed_pick(graphs, ms, 0.9);
  const double heuristic_ms = ms[0];
  const std::pair<int, int> choice = blockings[best];
  std::ostringstream details;
  details << ms[best] << " ms; heuristic " << heuristic_ms << " ms";
  run.finish(std::to_string(choice.first) + "x" + std::to_string(16 * choice.second),
             details.str());
  db.store("attention", kTuneKey,
           {{"queries", choice.first},
            {"key_vectors", choice.second},
            {"tokens", kTuneTokens},
            {"ms", ms[best]},
            {"heuristic", heuristic_name},
            {"heuristic_ms", heuristic_ms}});
  return choice;
}

}  // namespace

bool valid_attention_cpu_blocking(int queries, int key_vectors) {
  return (queries == 4 || queries == 6 || queries == 8 || queries == 12) &&
         (key_vectors == 1 || key_vectors == 2);
}

std::pair<int, int> attention_cpu_blocking(Graph& g) {
  const Tuning& tu = g.tuning();
  if (tu.attn_cpu_queries > 0 && tu.attn_cpu_key_vectors > 0)
    return {tu.attn_cpu_queries, tu.attn_cpu_key_vectors};
  if (tune_mode() != TuneMode::Off) {
    // Measured against today's heuristic (an entry measured against another is measured again).
    if (auto v = g.device().tuning_db().find("attention", kTuneKey,
                                             tu.heuristic_name("attention", kTuneKey))) {
      const std::pair<int, int> c{v->value("queries", 0), v->value("key_vectors", 0)};
      if (valid_attention_cpu_blocking(c.first, c.second)) return c;
    }
    return tune_attention_cpu(g);
  }
  return tu.attn_cpu_heuristic();
}

namespace {

// The shapes of an attention over qkv [b, h, w, 3D], checked.
struct AttentionShape {
  int B = 0, T = 0, D = 0, heads = 0;
};
AttentionShape attention_shape(const std::string& name, const Shape& s) {
  require(s.c % (3 * kAttentionHeadDim) == 0, "attention", name,
          "qkv " + s.str() + " must have 3 * D channels with D a multiple of 64");
  AttentionShape a;
  a.B = s.n;
  a.T = s.h * s.w;
  a.D = s.c / 3;
  a.heads = a.D / kAttentionHeadDim;
  require(a.T >= 1, "attention", name, "no tokens in " + s.str());
  return a;
}

double attention_flops(const AttentionShape& a) {
  return 4.0 * a.B * a.heads * double(a.T) * a.T * kAttentionHeadDim;
}

// The CPU variant's plan for one attention: its blocking (checked), the key padding Tp (a
// multiple of the key step) and the per-head key and value tensors [B, heads, Tp, 64] that
// attention_cpu reads (kernels/attention.cl: keys transposed in blocks of 16).
struct CpuAttentionPlan {
  int queries = 0, key_vectors = 0, Tp = 0;
  TensorId kt = kNoTensor, vp = kNoTensor;
};
CpuAttentionPlan cpu_attention_plan(Graph& g, const std::string& name, const AttentionShape& a) {
  CpuAttentionPlan p;
  std::tie(p.queries, p.key_vectors) = attention_cpu_blocking(g);
  require(valid_attention_cpu_blocking(p.queries, p.key_vectors), "attention", name,
          "CPU blocking " + std::to_string(p.queries) + "x" + std::to_string(p.key_vectors) + ": " +
              kAttentionCpuBlockingRule);
  require(kCpuQueriesPerItem % p.queries == 0, "attention", name,
          "CPU blocking " + std::to_string(p.queries) + " does not divide " +
              std::to_string(kCpuQueriesPerItem) + " queries a work-item");
  p.Tp = static_cast<int>(round_up(a.T, 16 * p.key_vectors));
  const Shape packed{a.B, a.heads, p.Tp, kAttentionHeadDim};
  p.kt = g.tensor(name + ".kt", packed);
  p.vp = g.tensor(name + ".vp", packed);
  return p;
}

// The build options of attention_cpu for the plan.
std::string attention_cpu_options(const CpuAttentionPlan& p) {
  return "-DQB=" + std::to_string(p.queries) + " -DKV=" + std::to_string(p.key_vectors) +
         " -DNQ=" + std::to_string(kCpuQueriesPerItem / p.queries);
}

// attention_cpu over the queries q (qkv's first D channels, or a [.., D] tensor) and the
// plan's packed keys and values.
void add_attention_cpu(Graph& g, const std::string& name, const AttentionShape& a,
                       const CpuAttentionPlan& p, TensorId q, TensorId out) {
  const int sub_blocks = kCpuQueriesPerItem / p.queries;
  NodeDesc node;
  node.name = name;
  node.family = "attention";
  node.kernel = "attention_cpu";
  node.options = attention_cpu_options(p);
  node.args = {Arg::integer(a.T),     Arg::integer(p.Tp), Arg::integer(a.D),
               Arg::integer(a.heads), Arg::in(q),         Arg::integer(g.shape(q).c),
               Arg::in(p.kt),         Arg::in(p.vp),      Arg::out(out)};
  node.local = {kCpuGroup, 1, 1};
  node.global = {round_up(ceil_div(a.T, p.queries * sub_blocks), kCpuGroup), size_t(a.heads),
                 size_t(a.B)};
  node.flops = attention_flops(a);
  g.add_node(std::move(node));
}

}  // namespace

TensorId attention(Graph& g, const std::string& name, TensorId qkv) {
  const Shape s = g.shape(qkv);
  const AttentionShape a = attention_shape(name, s);
  const TensorId out = g.tensor(name, Shape{s.n, s.h, s.w, a.D});
  const Tuning& t = g.tuning();

  if (t.attention == KernelStyle::Tiled) {
    const int bq = t.attn_block_q, bk = t.attn_block_k;
    const std::string misfit = tiled_attention_misfit(t, g.device().info());
    require(misfit.empty(), "attention", name, misfit);
    NodeDesc node;
    node.name = name;
    node.family = "attention";
    node.kernel = "attention_tiled";
    node.options = "-DBQ=" + std::to_string(bq) + " -DBK=" + std::to_string(bk);
    node.args = {Arg::integer(a.T), Arg::integer(a.D), Arg::in(qkv), Arg::out(out)};
    node.local = {size_t(bq), 1, 1};
    node.global = {round_up(a.T, bq), size_t(a.heads), size_t(a.B)};
    node.flops = attention_flops(a);
    g.add_node(std::move(node));
    return out;
  }

  // CPU style: each head's keys (transposed in blocks of 16) and values copied first (one pass
  // over k and v, 2*T*D values), so that the attention proper streams them sequentially. Keys
  // are padded with zeros to a multiple of the kernel's key step.
  const CpuAttentionPlan p = cpu_attention_plan(g, name, a);
  NodeDesc pack;
  pack.name = name + ".pack";
  pack.family = "attention";
  pack.kernel = "attention_pack";
  // attention_pack reads none of them: from the attention's own program, one build fewer (the
  // tuner's graphs and any graph of this path built a program for the pack alone).
  pack.options = attention_cpu_options(p);
  pack.args = {Arg::integer(a.T), Arg::integer(p.Tp), Arg::integer(a.D), Arg::integer(a.heads),
               Arg::in(qkv),      Arg::out(p.kt),     Arg::out(p.vp)};
  pack.local = {1, 1};
  pack.global = {size_t(p.Tp / 16), size_t(a.B) * a.heads};
  g.add_node(std::move(pack));
  add_attention_cpu(g, name, a, p, qkv, out);
  return out;
}

TensorId qkv_attention(Graph& g, const std::string& name, TensorId x, const LinearWeights& w) {
  // On either path: the CPU one's key/value pack refuses an activation too (gemm_into).
  require(w.act == Act::None, "attention", name, "the q|k|v projection takes no activation");
  const Shape xs = g.shape(x);
  const Tuning& t = g.tuning();
  if (t.attention == KernelStyle::Tiled || t.gemm == KernelStyle::Tiled) {
    const TensorId qkv = g.tensor(name + ".qkv", Shape{xs.n, xs.h, xs.w, w.out});
    gemm_into(g, name + ".qkv", x, 0, w, qkv, 0);
    return attention(g, name, qkv);
  }
  const AttentionShape a = attention_shape(name, Shape{xs.n, xs.h, xs.w, w.out});
  // The projection stores the queries alone ([.., D]) and the keys and values packed.
  const TensorId q = g.tensor(name + ".q", Shape{xs.n, xs.h, xs.w, a.D});
  const CpuAttentionPlan p = cpu_attention_plan(g, name, a);
  GemmEpilogue e;
  e.kv = {p.kt, p.vp, a.T, p.Tp};
  gemm_into(g, name + ".qkv", x, 0, w, q, 0, e);
  const TensorId out = g.tensor(name, Shape{xs.n, xs.h, xs.w, a.D});
  add_attention_cpu(g, name, a, p, q, out);
  return out;
}

}  // namespace waft::ops
