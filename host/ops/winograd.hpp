// Stride-1, pad-1 3x3 convolutions by Winograd F(m x m, 3x3), m = 2, 4 or 6 (kernels/winograd.cl):
// the same contract as conv2d_into (fused bias, activation, residual, channel slices of input,
// output and residual, any batch and size), fewer multiplications (36 per 16 outputs at m = 4
// and 64 per 36 at m = 6, instead of 144 and 324) at a rounding error a few times the direct
// convolution's. The weights are transformed once at load time (U = G w G^T, in double).
// conv2d_into routes here when the graph's Tuning::conv_winograd asked upload_conv2d for the
// transformed weights.
#pragma once

#include <vector>

#include "host/ops/conv2d.hpp"

namespace waft::ops {

// Tiles a run (GEMM rows of the micro-kernel) for a row of tiles_x tiles: at most max_rows, the
// register (and scratch) limit, and down to 3/4 of it where that computes fewer tiles past the
// row's end.
int winograd_run_tiles(int tiles_x, int max_rows);
// Runs of tiles that share one pass over U: the forced count (Tuning::winograd_run_group) or
// as many as have their scratch (run_scratch bytes each) within Tuning::winograd_group_bytes,
// and no more than leave 4 work-items a compute unit when each takes a group (total_runs in
// the convolution); at least 1, at most `runs` (a row's) and, where one run fits, what the
// local memory (`budget` bytes) holds.
int winograd_run_group(const Tuning& t, size_t run_scratch, size_t budget, int runs, int total_runs,
                       int compute_units);

// Transform-domain size (m + 2)^2 of F(m x m, 3x3); throws for m other than 2, 4 or 6.
int winograd_alpha2(int m);
// Whether F(m x m, 3x3) can take a conv with `cin` input channels on this graph's device (its
// per-work-item scratch fits the local memory) and the graph's kernels are CPU-style.
bool winograd_supported(Graph& g, int cin, int m);

// G of F(m x m, 3x3), alpha x 3 row-major (alpha = m + 2), in double.
std::vector<double> winograd_g(int m);

// PyTorch [cout, cin, 3, 3] -> U = G w G^T (computed in double, rounded once), packed for the
// kernel: element (xi, ci, o) at ((o / cn * alpha2 + xi) * c16 + ci) * cn + o % cn with
// cn = 16 * nv and c16 = cin rounded up to 16; zero rows past cin, zero columns past cout.
std::vector<float> winograd_transform_weight(const std::vector<float>& w, int cout, int cin, int m,
                                             int nv);

// Transforms and uploads the weights as a graph constant of shape
// [ceil(cout / cn), alpha2, c16, cn] (the shape tells the launcher m and the channel block).
TensorId upload_winograd_weight(Graph& g, const std::string& name, const std::vector<float>& w,
                                int cout, int cin, int m);

// conv2d_into(g, name, x, x_offset, w, 1, 1, out, out_offset, e) through w.winograd (which must
// be set); the shape checks are conv2d_into's, repeated here for direct callers.
void winograd_conv3x3_into(Graph& g, const std::string& name, TensorId x, int x_offset,
                           const Conv2dWeights& w, TensorId out, int out_offset,
                           const ConvEpilogue& e = {});

}  // namespace waft::ops
