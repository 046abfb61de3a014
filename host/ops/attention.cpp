#include "host/ops/attention.hpp"

namespace waft::ops {

namespace {
// Queries per work-item of attention_cpu (QB). 4 keeps the live accumulators within AVX2's 16
// vector registers; 8 spilled there (0.75x).
constexpr int kQueriesPerItem = 4;
constexpr int kKeyPad = 16;      // kt and vp rows are padded to a multiple (one float16)
constexpr size_t kCpuGroup = 8;  // query blocks per work-group (fixed local size)
}  // namespace

TensorId attention(Graph& g, const std::string& name, TensorId qkv) {
  const Shape s = g.shape(qkv);
  require(s.c % (3 * kAttentionHeadDim) == 0, "attention", name,
          "qkv " + s.str() + " must have 3 * D channels with D a multiple of 64");
  const int D = s.c / 3, heads = D / kAttentionHeadDim;
  const int B = s.n;
  const int T = s.h * s.w;
  require(T >= 1, "attention", name, "no tokens in " + s.str());
  const TensorId out = g.tensor(name, Shape{s.n, s.h, s.w, D});
  const double flops = 4.0 * B * heads * double(T) * T * kAttentionHeadDim;
  const Tuning& t = g.tuning();

  if (t.attention == KernelStyle::Tiled) {
    const int bq = t.attn_block_q, bk = t.attn_block_k;
    require(bq >= 1 && bk >= 1, "attention", name, "attn_block_q/attn_block_k must be positive");
    const DeviceInfo& info = g.device().info();
    const size_t local_bytes = 2 * size_t(bk) * kAttentionHeadDim * sizeof(float);
    require(size_t(bq) <= info.max_work_group_size, "attention", name,
            "attn_block_q=" + std::to_string(bq) + " exceeds the device's work-group limit " +
                std::to_string(info.max_work_group_size));
    require(local_bytes <= info.local_mem_bytes, "attention", name,
            "attn_block_k=" + std::to_string(bk) + " needs " + std::to_string(local_bytes) +
                " bytes of local memory, the device has " + std::to_string(info.local_mem_bytes));
    NodeDesc node;
    node.name = name;
    node.family = "attention";
    node.kernel = "attention_tiled";
    node.options = "-DBQ=" + std::to_string(bq) + " -DBK=" + std::to_string(bk);
    node.args = {Arg::integer(T), Arg::integer(D), Arg::in(qkv), Arg::out(out)};
    node.local = {size_t(bq), 1, 1};
    node.global = {round_up(T, bq), size_t(heads), size_t(B)};
    node.flops = flops;
    g.add_node(std::move(node));
    return out;
  }

  // CPU style: each head's keys (transposed in blocks of 16) and values copied first (one pass
  // over k and v, 2*T*D values), so that the attention proper streams them sequentially.
  const int Tp = static_cast<int>(round_up(T, kKeyPad));
  const Shape packed{B, heads, Tp, kAttentionHeadDim};
  const TensorId kt = g.tensor(name + ".kt", packed);
  const TensorId vp = g.tensor(name + ".vp", packed);
  NodeDesc pack;
  pack.name = name + ".pack";
  pack.family = "attention";
  pack.kernel = "attention_pack";
  pack.args = {Arg::integer(T), Arg::integer(Tp), Arg::integer(D), Arg::integer(heads),
               Arg::in(qkv),    Arg::out(kt),     Arg::out(vp)};
  pack.local = {1, 16, 1};
  pack.global = {size_t(Tp / kKeyPad), size_t(kAttentionHeadDim), size_t(B) * heads};
  g.add_node(std::move(pack));

  NodeDesc node;
  node.name = name;
  node.family = "attention";
  node.kernel = "attention_cpu";
  node.options = "-DQB=" + std::to_string(kQueriesPerItem);
  node.args = {Arg::integer(T), Arg::integer(Tp), Arg::integer(D), Arg::integer(heads),
               Arg::in(qkv),    Arg::in(kt),      Arg::in(vp),     Arg::out(out)};
  node.local = {kCpuGroup, 1, 1};
  node.global = {round_up(ceil_div(T, kQueriesPerItem), kCpuGroup), size_t(heads), size_t(B)};
  node.flops = flops;
  g.add_node(std::move(node));
  return out;
}

}  // namespace waft::ops
