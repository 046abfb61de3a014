// Multi-head self-attention (kernels/attention.cl): softmax(q k^T / sqrt(64)) v per head, with
// the online (flash) softmax, so the T x T scores are never stored. The variant (CPU-style or
// local-memory tiles) comes from the graph's Tuning (attention, attn_block_q, attn_block_k).
#pragma once

#include "host/ops/gemm.hpp"
#include "host/ops/op_util.hpp"

namespace waft::ops {

constexpr int kAttentionHeadDim = 64;

// qkv: the fused projection [b, h, w, 3D] (T = h*w tokens per sample) with channels
// [q | k | v], each holding D / 64 heads of 64 contiguous channels, D a multiple of 64.
// Returns a new tensor [b, h, w, D] with head h at channels h*64..h*64+63.
TensorId attention(Graph& g, const std::string& name, TensorId qkv);

// The fused q|k|v projection x W + b (w: D -> 3D outputs) and attention() over it, on tokens x
// [b, h, w, D]. Where the graph's GEMM and attention are both CPU-style, the projection's
// epilogue writes the keys and values straight into the per-head layouts attention_cpu streams
// (kernels/gemm.cl, QKV_PACK): no attention_pack pass. Node names: name + ".qkv" (the
// projection), name (the attention), and otherwise name + ".pack" (ops::attention's).
TensorId qkv_attention(Graph& g, const std::string& name, TensorId x, const LinearWeights& w);

// (queries per sub-block, key vectors per step) of the CPU variant on this graph's device: the
// tuning's forced pair, else the device's stored choice, else (WAFT_TUNE not off) measured now
// among Tuning::attn_cpu_candidates() and stored, else the heuristic.
std::pair<int, int> attention_cpu_blocking(Graph& g);

// Whether the CPU variant is built for this blocking: queries per sub-block 4, 6, 8 or 12 and 1
// or 2 vectors of 16 keys per step (the set kernels/attention.cl checks with #error), and the
// rule in words for error messages.
bool valid_attention_cpu_blocking(int queries, int key_vectors);
constexpr const char* kAttentionCpuBlockingRule = "queries 4, 6, 8 or 12, key vectors 1 or 2";

}  // namespace waft::ops
