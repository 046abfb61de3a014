// A transposed convolution (kernel = stride = S) followed by a 3x3 convolution (pad 1, no bias)
// as one linear map over channels-last tensors (host/ops/upconv.hpp has the algebra):
//   Y[n, S*ty + i, S*tx + j, f] = sum over the slots (oy, ox) of sub-position (i, j) whose token
//       (ty + oy, tx + ox) is inside the h x w grid of
//       bias[(i, j), slot][f] + sum_c u[n, ty + oy, tx + ox, c] E[(i, j), slot][c][f]
// with the token offsets of a sub-position {-1, 0} at i = 0, {0, 1} at i = S - 1, {0} between
// (S >= 2), slot = ry * 2 + rx for the ry-th offset of i and the rx-th of j. E is float,
// [S*S][4][F/16 blocks][C][16]; bias [S*S][4][16 * blocks].
//
// upconv3x3_cpu (CPU drivers): a work-item per (RM neighbouring tokens of a row, sub-position,
// block of 16 output channels), the gemm_cpu micro-kernel: RM named float16 accumulators, per
// input channel one vload16 of E and RM broadcasts. Tokens outside the grid read a row of zeros
// (the `zeros` argument) instead of branching in the loop; their bias is left out.

#ifndef RM
#define RM 6
#endif

#if RM > 0
#define UIF0(x) x
#else
#define UIF0(x)
#endif
#if RM > 1
#define UIF1(x) x
#else
#define UIF1(x)
#endif
#if RM > 2
#define UIF2(x) x
#else
#define UIF2(x)
#endif
#if RM > 3
#define UIF3(x) x
#else
#define UIF3(x)
#endif
#if RM > 4
#define UIF4(x) x
#else
#define UIF4(x)
#endif
#if RM > 5
#define UIF5(x) x
#else
#define UIF5(x)
#endif
#if RM > 6
#define UIF6(x) x
#else
#define UIF6(x)
#endif
#if RM > 7
#define UIF7(x) x
#else
#define UIF7(x)
#endif
#if RM > 8
#error "RM must be 1 to 8"
#endif
#define FOR_R(M_) \
  UIF0(M_(0)) UIF1(M_(1)) UIF2(M_(2)) UIF3(M_(3)) UIF4(M_(4)) UIF5(M_(5)) UIF6(M_(6)) UIF7(M_(7))

// Global size (round_up(total, group), N * h); total = S*S * blocks * ceil(w / RM) work-items a
// token row, the token blocks fastest (neighbouring work-items share E's block).
__kernel void upconv3x3_cpu(int N, int h, int w, int C, int F, int S, int total,
                            __global const store_t* u, __global const float* E,
                            __global const float* bias, __global const store_t* zeros,
                            __global store_t* Y) {
  const int id = get_global_id(0), row = get_global_id(1);
  if (id >= total || row >= N * h) return;
  const int xblocks = (w + RM - 1) / RM, nb = (F + 15) / 16;
  const int xb = id % xblocks, t = id / xblocks;
  const int fb = t % nb, sp = t / nb;
  const int i = sp / S, j = sp % S;
  const int n = row / h, ty = row % h;
  const int x0 = xb * RM;
  const int ny = i == 0 || i == S - 1 ? 2 : 1, nx = j == 0 || j == S - 1 ? 2 : 1;
  const int oy0 = i == 0 ? -1 : 0, ox0 = j == 0 ? -1 : 0;
#define ACC(r) float16 acc##r = (float16)(0.0f);
  FOR_R(ACC)
#undef ACC
  for (int ry = 0; ry < ny; ++ry) {
    const int yy = ty + oy0 + ry;
    const bool row_in = yy >= 0 && yy < h;
    for (int rx = 0; rx < nx; ++rx) {
      const int slot = ry * 2 + rx;
      const int dx = ox0 + rx;
#define PTR(r)                                                                                \
  const bool in##r = row_in && x0 + r < w && x0 + r + dx >= 0 && x0 + r + dx < w;            \
  __global const store_t* p##r = in##r ? u + ((size_t)(n * h + yy) * w + x0 + r + dx) * C \
                                       : zeros;
      FOR_R(PTR)
#undef PTR
      __global const float* e = E + ((size_t)(sp * 4 + slot) * nb + fb) * C * 16;
#pragma unroll 4
      for (int c = 0; c < C; ++c) {
        const float16 b = vload16(c, e);
#define STEP(r) acc##r = fma((float16)(load1(p##r, c)), b, acc##r);
        FOR_R(STEP)
#undef STEP
      }
      const float16 bv = vload16(0, bias + (size_t)(sp * 4 + slot) * 16 * nb + fb * 16);
#define BIAS(r) \
  if (in##r) acc##r += bv;
      FOR_R(BIAS)
#undef BIAS
    }
  }
  const int Wo = w * S;
#define STORE(r)                                                                            \
  if (x0 + r < w)                                                                           \
    store_epilogue16(acc##r, fb * 16, ((size_t)(n * h + ty) * S + i) * Wo + (x0 + r) * S + j, \
                     F, zeros, 0, zeros, 0, 0, Y, 0, F, 0);
  FOR_R(STORE)
#undef STORE
}
