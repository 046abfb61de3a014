#include "host/ops/gemm.hpp"

#include <algorithm>
#include <sstream>

#include "host/parallel.hpp"
#include "host/program_cache.hpp"
#include "host/tensor.hpp"

namespace waft::ops {

namespace {

// Shapes below this many multiply-adds per output row (n * k) keep the heuristic: they cost
// little in the network, and the tests' many small shapes stay deterministic. 48 x 48 is in:
// the DPT heads' pixel-sized 48 -> 48 projections (out_conv, init.fc1) take 45-70 ms of
// DAv2S-4 at 272x480.
constexpr long kTuneMinColumnsTimesDepth = 48 * 48;

}  // namespace

std::string gemm_tuning_key(int n, int k, Act act) {
  // The bias-only key has no suffix: the committed tables' entries keep serving it.
  const std::string key = "n=" + std::to_string(n) + " k=" + std::to_string(k);
  return act == Act::None ? key : key + " " + act_name(act);
}

namespace {

// Rows the tuner measures with: pixel-sized GEMMs (small n * k, one row per pixel of a
// half-resolution map) and token-sized ones (a ViT's 34 x 60 tokens at 544 x 960, a multiple of
// the micro-tiles' rows).
int tune_rows(int n, int k) {
  return long(n) * k <= 16384 ? 32768 : 2040;
}

// One GEMM with bias, the activation `act` and this tile, compiled, its input written: a tuner
// candidate.
std::unique_ptr<Graph> gemm_tile_graph(const std::shared_ptr<Device>& dev, int m, int n, int k,
                                       Act act, const GemmTile& t) {
  auto g = std::make_unique<Graph>(dev);
  Tuning tu = g->tuning();
  tu.gemm_cpu_rows = t.rows;
  tu.gemm_cpu_col_vectors = t.col_vectors;
  g->set_tuning(tu);
  std::vector<float> w(size_t(n) * k), b(n), x(size_t(m) * k);
  for (size_t i = 0; i < w.size(); ++i) w[i] = float(int(i * 7 % 13) - 6) * 0.01f;
  for (size_t i = 0; i < x.size(); ++i) x[i] = float(int(i * 5 % 11) - 5) * 0.1f;
  for (int i = 0; i < n; ++i) b[i] = 0.01f * i;
  const TensorId xi = g->input("x", Shape{1, 1, m, k});
  const LinearWeights lw = upload_linear(*g, "tune", w, b, n, k, act);
  const TensorId y = linear(*g, "tune", xi, lw);
  g->mark_output(y);
  g->compile();
  g->write(xi, x);
  return g;
}

GemmTile tune_gemm_cpu(Graph& g, int n, int k, Act act) {
  TuningDb& db = g.device().tuning_db();
  std::lock_guard<std::recursive_mutex> lock(db.measuring());
  const std::string key = gemm_tuning_key(n, k, act);
  const Tuning& tu = g.tuning();
  const GemmTile heuristic = tu.gemm_cpu_heuristic(n);
  if (auto v = db.find("gemm", key,
                       tu.heuristic_name("gemm", key)))  // measured by another thread meanwhile
    return {v->value("rows", 0), v->value("col_vectors", 0)};
  const int m = tune_rows(n, k);
  std::vector<GemmTile> tiles{heuristic};
  for (const GemmTile& c : tu.gemm_cpu_candidates())
    if (!(c == heuristic)) tiles.push_back(c);
  TuningRun run(g, "gemm " + key, tiles.size(),
                "gemm " + std::to_string(m) + "x" + std::to_string(n) + "x" + std::to_string(k) +
                    (act == Act::None ? "" : std::string(" + ") + act_name(act)));
  if (!run.granted()) return heuristic;
  std::vector<std::unique_ptr<Graph>> graphs;
  for (const GemmTile& t : tiles)
    graphs.push_back(gemm_tile_graph(g.device_ptr(), m, n, k, act, t));
  // At least 3 runs and 30 ms of them each (small shapes are noisy), at most 20.
  std::vector<double> ms = tuner_race_ms(graphs, 3, 20, 30);
  const size_t best = tuner_confirmed_pick(graphs, ms, kTuneMargin);
  const double heuristic_ms = ms[0];
  std::ostringstream details;
  details << ms[best] << " ms; heuristic " << heuristic.str() << " " << heuristic_ms << " ms";
  run.finish(tiles[best].str(), details.str());
  db.store("gemm", key,
           {{"rows", tiles[best].rows},
            {"col_vectors", tiles[best].col_vectors},
            {"m", m},
            {"ms", ms[best]},
            {"heuristic", tu.heuristic_name("gemm", key)},
            {"heuristic_ms", heuristic_ms}});
  return tiles[best];
}

}  // namespace

GemmTile gemm_cpu_tile(Graph& g, int n, int k, Act act) {
  const Tuning& tu = g.tuning();
  if (tu.gemm_cpu_forced().valid()) return tu.gemm_cpu_forced();
  const TuneMode mode = tune_mode();
  if (mode != TuneMode::Off) {
    // Measured against today's heuristic (an entry measured against another is measured again).
    const std::string key = gemm_tuning_key(n, k, act);
    if (auto v = g.device().tuning_db().find("gemm", key, tu.heuristic_name("gemm", key))) {
      const GemmTile t{v->value("rows", 0), v->value("col_vectors", 0)};
      if (t.valid()) return t;
    }
    if (long(n) * k >= kTuneMinColumnsTimesDepth) return tune_gemm_cpu(g, n, k, act);
  }
  return tu.gemm_cpu_heuristic(n);
}

std::vector<float> pack_linear_weight(const std::vector<float>& w_out_in, int out, int in) {
  if (w_out_in.size() != static_cast<size_t>(out) * in)
    throw Error("pack_linear_weight: " + std::to_string(w_out_in.size()) + " values for [" +
                std::to_string(out) + ", " + std::to_string(in) + "]");
  const int ldb = gemm_ldb(out);
  std::vector<float> p(static_cast<size_t>(in) * ldb, 0.f);
  for (int o = 0; o < out; ++o)
    for (int i = 0; i < in; ++i) p[static_cast<size_t>(i) * ldb + o] = w_out_in[size_t(o) * in + i];
  return p;
}

std::vector<float> pack_linear_panels(const std::vector<float>& w_out_in, int out, int in,
                                      int panel) {
  if (w_out_in.size() != static_cast<size_t>(out) * in || panel < 1)
    throw Error("pack_linear_panels: " + std::to_string(w_out_in.size()) + " values for [" +
                std::to_string(out) + ", " + std::to_string(in) + "]");
  const int panels = ceil_div(out, panel);
  std::vector<float> p(static_cast<size_t>(panels) * in * panel, 0.f);
  // Panels are disjoint: spread over threads (76.8 M values for DAv2S-4).
  parallel_for(panels, [&](int pb) {
    for (int o = pb * panel; o < std::min(out, (pb + 1) * panel); ++o)
      for (int i = 0; i < in; ++i)
        p[(static_cast<size_t>(pb) * in + i) * panel + o % panel] = w_out_in[size_t(o) * in + i];
  });
  return p;
}

std::vector<float> pack_channel_vector(const std::vector<float>& v, int out) {
  if (v.size() != static_cast<size_t>(out))
    throw Error("pack_channel_vector: " + std::to_string(v.size()) + " values for " +
                std::to_string(out) + " channels");
  std::vector<float> p(gemm_ldb(out), 0.f);
  std::copy(v.begin(), v.end(), p.begin());
  return p;
}

namespace {

// Both upload_linear forms: `weight` and `bias` give the PyTorch-layout data when a constant is
// made (only when the pool lacks it).
LinearWeights upload_linear_from(Graph& g, const std::string& name,
                                 const std::function<const std::vector<float>&()>& weight,
                                 const std::function<const std::vector<float>&()>& bias,
                                 bool has_bias, int out, int in, Act act) {
  LinearWeights lw;
  lw.in = in;
  lw.out = out;
  lw.act = act;
  if (g.tuning().gemm == KernelStyle::CPU) {
    lw.tile = gemm_cpu_tile(g, out, in, act);
    lw.panel = 16 * lw.tile.col_vectors;
    const int panel = lw.panel;
    lw.w = g.constant(
        name + ".weight", Shape{1, ceil_div(out, panel), in, panel},
        [&] { return pack_linear_panels(weight(), out, in, panel); }, g.storage());
  } else {
    lw.w = g.constant(
        name + ".weight", Shape{1, 1, in, gemm_ldb(out)},
        [&] { return pack_linear_weight(weight(), out, in); }, g.storage());
  }
  if (has_bias)
    lw.bias = g.constant(
        name + ".bias", Shape{1, 1, 1, gemm_ldb(out)},
        [&] { return pack_channel_vector(bias(), out); }, g.storage());
  return lw;
}

}  // namespace

LinearWeights upload_linear(Graph& g, const std::string& name, const std::vector<float>& w_out_in,
                            const std::vector<float>& bias, int out, int in, Act act) {
  return upload_linear_from(
      g, name, [&]() -> const std::vector<float>& { return w_out_in; },
      [&]() -> const std::vector<float>& { return bias; }, !bias.empty(), out, in, act);
}

LinearWeights upload_linear(
    Graph& g, const std::string& name,
    const std::function<void(std::vector<float>& w_out_in, std::vector<float>& bias)>& make,
    bool has_bias, int out, int in, Act act) {
  std::vector<float> w, b;
  bool made = false;
  auto ensure = [&] {
    if (made) return;
    make(w, b);
    made = true;
    if (w.size() != size_t(out) * in || b.size() != (has_bias ? size_t(out) : 0))
      throw Error("upload_linear '" + name + "': derived weight of " + std::to_string(w.size()) +
                  " values and bias of " + std::to_string(b.size()) + " for [" +
                  std::to_string(out) + ", " + std::to_string(in) + "]");
  };
  return upload_linear_from(
      g, name,
      [&]() -> const std::vector<float>& {
        ensure();
        return w;
      },
      [&]() -> const std::vector<float>& {
        ensure();
        return b;
      },
      has_bias, out, in, act);
}

void gemm_into(Graph& g, const std::string& name, TensorId x, int x_offset, const LinearWeights& w,
               TensorId out, int out_offset, const GemmEpilogue& e) {
  const Shape xs = g.shape(x), os = g.shape(out);
  const int M = static_cast<int>(xs.pixels());
  const int N = w.out, K = w.in;
  require(x_offset >= 0 && x_offset + K <= xs.c, "gemm", name,
          "input channels [" + std::to_string(x_offset) + ", " + std::to_string(x_offset + K) +
              ") exceed " + xs.str());
  require(static_cast<int>(os.pixels()) == M, "gemm", name,
          "output " + os.str() + " and input " + xs.str() + " differ in rows");
  // With a key/value pack only the queries, the first third of the columns, go to `out`.
  const int out_columns = e.kv.kt != kNoTensor ? N / 3 : N;
  require(out_offset >= 0 && out_offset + out_columns <= os.c, "gemm", name,
          "output channels exceed " + os.str());
  const Shape ws = g.shape(w.w);
  const bool tiled_variant = g.tuning().gemm == KernelStyle::Tiled;
  if (w.panel) {
    require(!tiled_variant && w.tile.valid() && w.panel == 16 * w.tile.col_vectors, "gemm", name,
            "weights packed in panels of " + std::to_string(w.panel) +
                " columns for another kernel variant (upload them with this graph's tuning)");
    require(ws.h == ceil_div(N, w.panel) && ws.w == K && ws.c == w.panel, "gemm", name,
            "weight tensor " + ws.str() + " is not packed for in=" + std::to_string(K) +
                ", out=" + std::to_string(N));
  } else {
    require(tiled_variant, "gemm", name,
            "row-major weights need the tiled variant (upload them with this graph's tuning)");
    require(ws.w == K && ws.c == gemm_ldb(N), "gemm", name,
            "weight tensor " + ws.str() + " is not packed for in=" + std::to_string(K) +
                ", out=" + std::to_string(N));
  }
  int ldr = 0;
  if (e.residual != kNoTensor) {
    const Shape rs = g.shape(e.residual);
    require(static_cast<int>(rs.pixels()) == M && rs.c >= N, "gemm", name,
            "residual " + rs.str() + " does not match the output rows/channels");
    ldr = rs.c;
  }
  const Tuning& t = g.tuning();
  const bool tiled = t.gemm == KernelStyle::Tiled;
  const KeyValuePack& kv = e.kv;
  if (kv.kt != kNoTensor) {
    require(!tiled, "gemm", name, "the key/value pack is for the CPU-style kernel only");
    require(w.act == Act::None && e.scale == kNoTensor && e.residual == kNoTensor, "gemm", name,
            "the key/value pack takes no activation, scale or residual");
    require(N % (3 * 64) == 0 && out_offset == 0, "gemm", name,
            "the key/value pack needs 3D columns, D a multiple of 64, at output channel 0");
    require(kv.tokens >= 1 && M % kv.tokens == 0, "gemm", name,
            "the key/value pack's " + std::to_string(kv.tokens) +
                " tokens a sample do not divide " + std::to_string(M) + " rows");
    require(kv.padded >= kv.tokens && kv.padded % 16 == 0, "gemm", name,
            "the key/value pack's padded length " + std::to_string(kv.padded) +
                " is not a multiple of 16 at or above its " + std::to_string(kv.tokens) +
                " tokens");
    require(kv.kt != kv.vp, "gemm", name, "the keys and values need tensors of their own");
    const Shape want{M / kv.tokens, N / (3 * 64), kv.padded, 64};
    require(kv.vp != kNoTensor && g.shape(kv.kt) == want && g.shape(kv.vp) == want, "gemm", name,
            "the key/value pack's tensors are not " + want.str());
  }
  NodeDesc node;
  node.name = name;
  node.family = "gemm";
  // GELU in every GEMM program, so that the linear layers with and without it (and the tuner's
  // candidates for both) share programs.
  node.options = epilogue_options(act_bit(Act::Gelu) | act_bit(w.act));
  const TensorId dummy = w.w;  // a valid buffer for operands the variant never reads
  const bool in_place = e.residual == out;
  const int epi =
      epilogue_flags(w.bias != kNoTensor, e.scale != kNoTensor, e.residual != kNoTensor, w.act);
  node.args = {Arg::integer(M),
               Arg::integer(N),
               Arg::integer(K),
               Arg::in(x),
               Arg::integer(x_offset),
               Arg::integer(xs.c),
               Arg::in(w.w),
               Arg::integer(w.panel ? w.panel : gemm_ldb(N)),
               Arg::in(w.bias != kNoTensor ? w.bias : dummy),
               e.scale != kNoTensor ? Arg::in_f32(e.scale) : Arg::in(dummy),
               Arg::in(e.residual != kNoTensor ? e.residual : dummy),
               Arg::integer(0),
               Arg::integer(ldr),
               in_place ? Arg::inout(out) : Arg::out(out),
               Arg::integer(out_offset),
               Arg::integer(os.c),
               Arg::integer(epi)};
  node.variant = "epi=" + std::to_string(epi);
  if (kv.kt != kNoTensor) {
    node.options += " -DQKV_PACK=1";
    node.args.insert(node.args.end(), {Arg::integer(kv.tokens), Arg::integer(kv.padded),
                                       Arg::out(kv.kt), Arg::out(kv.vp)});
  }
  if (tiled) {
    const std::string misfit = tiled_gemm_misfit(t, g.device().info());
    require(misfit.empty(), "gemm", name, misfit);
    node.kernel = "gemm_tiled";
    node.options += " -DTM=" + std::to_string(t.gemm_tm) + " -DTN=" + std::to_string(t.gemm_tn) +
                    " -DTK=" + std::to_string(t.gemm_tk) + " -DWM=" + std::to_string(t.gemm_wm) +
                    " -DWN=" + std::to_string(t.gemm_wn);
    node.local = {size_t(t.gemm_tn / t.gemm_wn), size_t(t.gemm_tm / t.gemm_wm)};
    node.global = {size_t(ceil_div(N, t.gemm_tn)) * node.local[0],
                   size_t(ceil_div(M, t.gemm_tm)) * node.local[1]};
  } else {
    node.kernel = "gemm_cpu";
    const int rm = w.tile.rows, cn = 16 * w.tile.col_vectors;
    node.options += " -DRM=" + std::to_string(rm) + " -DCB=" + std::to_string(w.tile.col_vectors) +
                    prefetch_option(g.device().info());
    // Row blocks along dimension 0, which PoCL runs innermost (in a group and from one group
    // to the next, within a chunk of rows when there are chunks): consecutive work-items go down
    // the rows of the same few column panels, so a panel of B (K x CN: 73 KiB at K = 384) is reread
    // from L2, where with column panels first every band of rows passed all of B (2.4 MiB for the
    // ViT MLPs, more than L2). DAv2S-4 at 272x480, four interleaved rounds: GEMM 635 -> 581 ms
    // (bench/RESULTS.md). Fixed local sizes (PoCL compiles one work-group function per local size):
    // 4 panels (or all, when fewer) x about 32 / that many row blocks, the best of 2x8 to 16x2
    // measured.
    const size_t cols = size_t(ceil_div(N, cn)), rows = size_t(ceil_div(M, rm));
    const size_t lc = std::min<size_t>(cols, 4);
    const size_t lr = 32 / lc;
    node.local = {lr, lc};
    node.global = {round_up(rows, lr), round_up(cols, lc)};
    // Row chunks (Tuning::gemm_row_chunk_bytes): whole work-groups of row blocks whose rows of A
    // take about that many bytes, as dimension 0; the chunks along dimension 2, which PoCL runs
    // outermost (its threads take work-groups in order, so the chunks run about one after the
    // other). Only where there is more than one. The chunks are of about equal size, each at
    // most that many bytes' worth of row blocks (rounded up to the work-group's rows): PoCL
    // deals each thread a run of consecutive work-groups (half of them, for two threads and a
    // few hundred groups), so the work-groups of a short last chunk, empty past its rows, left
    // one thread most of the work. 510 x 1536 x 384 (DAv2S-4's decoder MLP at 272x480): 48 + 16
    // blocks of rows, 190 GFLOP/s against 265 at 2040 rows; now 32 + 32, 1.34-1.43x faster
    // (bench/RESULTS.md, 2026-12-25).
    if (t.gemm_row_chunk_bytes > 0) {
      const size_t block_bytes = size_t(rm) * K * g.storage_bytes();
      const size_t most = round_up(std::max<size_t>(1, t.gemm_row_chunk_bytes / block_bytes), lr);
      if (most < rows) {
        const size_t chunks = (rows + most - 1) / most;
        const size_t chunk = round_up((rows + chunks - 1) / chunks, lr);
        node.local = {lr, lc, 1};
        node.global = {chunk, round_up(cols, lc), (rows + chunk - 1) / chunk};
      }
    }
  }
  allow_residual_in_place(g, node, e.residual, 0, out, out_offset);
  node.flops = 2.0 * M * N * K;
  node.fused_ops = (w.bias != kNoTensor) + (w.act != Act::None) + (e.scale != kNoTensor) +
                   (e.residual != kNoTensor);
  node.fused_bytes = node.fused_ops * 2.0 * M * N * g.storage_bytes();
  if (kv.kt != kNoTensor) {  // attention_pack's pass: the keys and values read and written
    node.fused_ops += 1;
    node.fused_bytes += 2.0 * (2.0 / 3.0) * M * N * g.storage_bytes();
  }
  g.add_node(std::move(node));
}

TensorId linear(Graph& g, const std::string& name, TensorId x, const LinearWeights& w,
                const GemmEpilogue& e) {
  Shape s = g.shape(x);
  s.c = w.out;
  const TensorId y = g.tensor(name, s);
  gemm_into(g, name, x, 0, w, y, 0, e);
  return y;
}

}  // namespace waft::ops
