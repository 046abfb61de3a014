// GEMM for linear layers and 1x1 convolutions (kernels/gemm.cl), with fused epilogues:
//   out[p, out_off + j] = residual[p, j] + scale[j] * act(sum_k x[p, x_off + k] W[k, j] + bias[j])
// over the rows p of a channels-last tensor. The variant (CPU-style or local-memory tiles) comes
// from the graph's Tuning.
#pragma once

#include <functional>
#include <vector>

#include "host/ops/op_util.hpp"

namespace waft::ops {

// Columns of packed weights are padded to a multiple of this (the CPU kernel's column block).
constexpr int kGemmColumnBlock = 32;
inline int gemm_ldb(int out) {
  return static_cast<int>(round_up(out, kGemmColumnBlock));
}

// PyTorch [out, in] (Linear, or a 1x1 Conv2d's [out, in, 1, 1]) -> [in, gemm_ldb(out)],
// zero-padded.
std::vector<float> pack_linear_weight(const std::vector<float>& w_out_in, int out, int in);
// PyTorch [out, in] -> column panels [ceil(out/panel)][in][panel], zero-padded: the layout of
// the CPU kernel, whose work-items then read their weights contiguously (row-major weights
// stride by a whole row per k, one TLB page per k at large widths).
std::vector<float> pack_linear_panels(const std::vector<float>& w_out_in, int out, int in,
                                      int panel);
// A per-output-channel vector (bias, layer-scale) zero-padded to gemm_ldb(out).
std::vector<float> pack_channel_vector(const std::vector<float>& v, int out);

struct LinearWeights {
  TensorId w = kNoTensor;     // [1, 1, in, gemm_ldb(out)], or panels [1, P, in, panel]
  TensorId bias = kNoTensor;  // [1, 1, 1, gemm_ldb(out)] or none
  int in = 0, out = 0;
  int panel = 0;  // 0: row-major (the tiled kernel's layout), else the CPU kernel's panel width
  GemmTile tile;  // the CPU micro-tile the panels were packed for (panel = 16 * col_vectors)
  // The activation of the layer's epilogue (gemm_into applies it): part of the weights, because
  // the CPU micro-tile above was chosen for it (gemm_cpu_tile).
  Act act = Act::None;
};

// The CPU micro-tile for a GEMM with n output columns and k inputs whose epilogue applies `act`
// on this graph's device: the tuning's forced tile, else the device's stored choice, else
// (WAFT_TUNE not off, and the shape large enough to matter) measured now among
// Tuning::gemm_cpu_candidates() and stored, else the heuristic. A GELU or SiLU epilogue is
// measured with its activation, under a key of its own (gemm_tuning_key): at 48 columns and 48
// inputs the GELU costs about a third of the GEMM (DAv2S-4 at 272x480 on a Zen 3, both 1 x 48,
// 1376 x 1 x 24 work-items: init.fc1 with GELU 84.6 GFLOP/s, out_conv without 121.6), so a tile
// timed without it is a choice for another kernel.
GemmTile gemm_cpu_tile(Graph& g, int n, int k, Act act = Act::None);

// The tuning database's key of a CPU GEMM shape: "n=48 k=48", "n=48 k=48 gelu", "... silu".
std::string gemm_tuning_key(int n, int k, Act act = Act::None);

// Packs (in the layout of the graph's GEMM variant) and uploads as graph constants a
// PyTorch-layout weight and optional bias. `act` is the activation the layer applies after the
// bias (LinearWeights::act): its CPU micro-tile is chosen for it (gemm_cpu_tile).
LinearWeights upload_linear(Graph& g, const std::string& name, const std::vector<float>& w_out_in,
                            const std::vector<float>& bias, int out, int in, Act act = Act::None);

// The same for weights derived at load time (two linear layers composed): `make` fills the
// PyTorch-layout weight [out, in] and the bias (empty: none, which has_bias must say), and is
// called only when the graph's constant pool lacks them (a model's later graphs skip it).
LinearWeights upload_linear(
    Graph& g, const std::string& name,
    const std::function<void(std::vector<float>& w_out_in, std::vector<float>& bias)>& make,
    bool has_bias, int out, int in, Act act = Act::None);

// Where a fused q|k|v projection's keys and values go instead of the output (CPU-style GEMM
// only; ops::qkv_attention): attention_cpu's per-head layouts (kernels/attention.cl), for
// `tokens` tokens a sample padded to `padded`. The queries go to the output as usual.
struct KeyValuePack {
  TensorId kt = kNoTensor, vp = kNoTensor;
  int tokens = 0, padded = 0;
};

// After the bias and the weights' activation (LinearWeights::act):
struct GemmEpilogue {
  TensorId scale = kNoTensor;     // [.., gemm_ldb(out)] per-channel scale (layer-scale), after act
  TensorId residual = kNoTensor;  // same rows as x, channels >= out; added last; may be `out`
  KeyValuePack kv{};              // with kv.kt set: bias only, out = 3D columns, D % 64 == 0
};

// Writes into channels [out_offset, out_offset + w.out) of an existing tensor `out` (so a
// channel concatenation needs no copy; with e.kv, only the queries' w.out / 3). x supplies
// channels [x_offset, x_offset + w.in).
void gemm_into(Graph& g, const std::string& name, TensorId x, int x_offset, const LinearWeights& w,
               TensorId out, int out_offset, const GemmEpilogue& e = {});

// A new tensor [n, h, w, w.out] = linear(x).
TensorId linear(Graph& g, const std::string& name, TensorId x, const LinearWeights& w,
                const GemmEpilogue& e = {});

}  // namespace waft::ops
