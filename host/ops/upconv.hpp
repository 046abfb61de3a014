// A transposed convolution with kernel = stride = s followed by a 3x3 convolution (pad 1, no
// bias), as one linear map (kernels/upconv.cl): the DPT heads' resize layer and scratch conv
// (ProjFeats' ConvTranspose2d(k = s = 8, 4, 2), then UpsampleFeats' layer_rn), with nothing
// between them. With U the transposed convolution's output and A = conv3x3(U),
//   A[n, s*Y + i, s*X + j, f] = sum over the 3x3 neighbours (dy, dx) inside the map of
//       sum_o W3[f, o, dy, dx] (bt[o] + sum_c u[n, Y', X', c] Wt[c, o, i', j'])
// where (Y', X') is the token that output pixel (s*Y + i + dy, s*X + j + dx) of U came from and
// (i', j') its place in that token's s x s patch. Each output pixel therefore reads one token
// (interior positions), two (a patch edge) or four (a corner): per sub-position (i, j) and
// token offset (oy, ox) in {-1, 0, 1}^2 the products are summed at load time (in double) into
// E[(i, j), (oy, ox)] = sum W3[., ., dy, dx] Wt[., ., i', j'] (c x f) and a bias vector, and the
// kernel is a GEMM over those. For s = 8 that is 1.6 products of c x f a pixel on average
// against the transposed convolution's c x o plus the 3x3 convolution's 9 o x f (Winograd:
// some 2), and the intermediate map U is never written.
//
// The kernel is CPU-style only: the graph uses the two ops on GPU-style devices.
#pragma once

#include <vector>

#include "host/ops/op_util.hpp"

namespace waft::ops {

struct UpConvWeights {
  TensorId e = kNoTensor;      // [s*s, 4 * nb, c, 16]: E packed (float), see compose_upconv3x3
  TensorId bias = kNoTensor;   // [s*s, 4, 1, 16 * nb]: the bias vectors (float)
  TensorId zeros = kNoTensor;  // [1, 1, 1, c] zeros: the rows of tokens outside the map
  int cin = 0, mid = 0, cout = 0, s = 0;
};

// Token offsets of sub-position i along one axis (stride s >= 2): {-1, 0} for i = 0, {0, 1} for
// i = s - 1, {0} otherwise; slot r of the list is offset oys[r]. The kernel derives the same.
std::vector<int> upconv_offsets(int i, int s);

// E and the bias vectors in double, rounded once, packed for the kernel:
//   e[(((i*s + j)*4 + ry*2 + rx)*nb + fb)*c + ci)*16 + f % 16]   (fb = f / 16)
//   bias[((i*s + j)*4 + ry*2 + rx)*16*nb + f]
// for slots (ry, rx) of upconv_offsets(i) x upconv_offsets(j), zero elsewhere (unused slots,
// columns past cout). wt is PyTorch's ConvTranspose2d weight [cin, mid, s, s], bt its bias
// [mid] (empty: none), w3 the Conv2d weight [cout, mid, 3, 3].
void compose_upconv3x3(const std::vector<float>& wt, const std::vector<float>& bt,
                       const std::vector<float>& w3, int cin, int mid, int cout, int s,
                       std::vector<float>& e, std::vector<float>& bias);

// Composes and uploads (graph constants, computed only when the graph's constant pool lacks
// them).
UpConvWeights upload_upconv3x3(Graph& g, const std::string& name, const std::vector<float>& wt,
                               const std::vector<float>& bt, const std::vector<float>& w3, int cin,
                               int mid, int cout, int s);

// A new tensor [n, h*s, w*s, cout] from u [n, h, w, cin].
TensorId upconv3x3(Graph& g, const std::string& name, TensorId u, const UpConvWeights& w);

}  // namespace waft::ops
