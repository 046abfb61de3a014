// InstanceNorm2d without affine parameters (kernels/instancenorm.cl), as torch.nn.InstanceNorm2d
// with affine=False and track_running_stats=False: every (sample, channel) of a channels-last
// [n, h, w, c] tensor is normalised over its h*w pixels with the biased variance, optionally
// followed by an activation (the network fuses SiLU).
#pragma once

#include "host/ops/op_util.hpp"

namespace waft::ops {

// Pixels per block of the parallel statistics reduction.
constexpr int kInstanceNormBlock = 256;

// Per-(sample, channel) statistics of x over h*w: a new tensor [n, 1, 1, 2c] holding, per
// sample, mean[0..c) then rstd[0..c) with rstd = 1 / sqrt(var + eps). Exposed so that a fused
// consumer can normalise on the fly. The network uses eps = 1e-5.
TensorId instance_norm_stats(Graph& g, const std::string& name, TensorId x, float eps);

// A new tensor, same shape as x: act((x - mean) * rstd) with the statistics of
// instance_norm_stats (of x or of a tensor with the same n and c).
TensorId instance_norm_apply(Graph& g, const std::string& name, TensorId x, TensorId stats,
                             Act act = Act::None);

// Both steps: stats as "<name>.stats", the result as "<name>".
TensorId instance_norm(Graph& g, const std::string& name, TensorId x, float eps,
                       Act act = Act::None);

}  // namespace waft::ops
