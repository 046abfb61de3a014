// Transposed 2-D convolution with kernel = stride = K (no overlap) over channels-last tensors:
//   Y[n, y*K + a, x*K + b, y_off + o] = act(bias[o] + sum_i X[n, y, x, x_off + i] * W[i, o, a, b])
// i.e. a GEMM [N*H*W, Cin] x [Cin, K*K*Cout] whose columns scatter to the K*K output pixels of
// each input pixel. Column j = (a*K + b)*ldt + o holds W[i, o, a, b] (each sub-pixel's Cout
// columns zero-padded to ldt, a multiple of BW = 16*NV, so a block never straddles two
// sub-pixels). Wt stores the [Cin, K*K*ldt] matrix in column panels of BW: element (i, j) at
// ((j / BW)*Cin + i)*BW + j % BW, so one work-item's weights are one contiguous stream (rows of
// K*K*ldt values, 12 KiB at K = 8 in float storage, cost a TLB miss per row). Repacked on the
// host from PyTorch's [Cin, Cout, K, K]. bias is padded to ldt.
// Build options: HAS_BIAS (0/1), ACT (ACT_*). Absent operands are any valid buffer, never read.
//
// Two variants of the same contract:
//  - conv_transpose_cpu: for CPU drivers (PoCL). One work-item computes PX (2 to 8) consecutive
//    input pixels times 16*NV channels of one sub-pixel in PX*NV *named* float16 accumulators;
//    no local memory, no barriers.
//  - conv_transpose_tiled: for GPUs, the local-memory GEMM tiling of kernels/gemm.cl with the
//    scattered store.

// NV and PX come from the launcher (host/ops/conv_transpose.cpp): the micro-kernel in
// kernels/common.cl, read before this file, is defined from them.
#if !defined(NV) || !defined(PX)
#error "conv_transpose.cl needs -DNV (float16 vectors of channels) and -DPX (pixels) per work-item"
#endif

#define BW (16 * NV)

#define CONVT_ARGS                                                                              \
  int M, int H, int W, int Cin, int Cout, int K, __global const store_t *X, int x_off, int ldx, \
      __global const store_t *Wt, int ldt, __global const store_t *bias, __global store_t *Y,   \
      int y_off, int ldy

// Output pixel (flat over [N, H*K, W*K]) of input pixel p (flat over [N, H, W]), sub-pixel a, b.
inline size_t out_pixel(int p, int a, int b, int H, int W, int K) {
  const int n = p / (H * W), rem = p - n * (H * W);
  const int y = rem / W, x = rem - y * W;
  return ((size_t)(n * H + y) * K + a) * ((size_t)W * K) + (size_t)x * K + b;
}

// FOR_PX(M), the PX pixels of a work-item: kernels/common.cl, beside the micro-kernel.

// Finishes pixel i's channels at its scattered output pixel.
// No residual here (HAS_RES = 0): Y stands in for the operand, never read.
#define STORE_VEC(acc, off) \
  store_epilogue16(acc, c0 + off, opix, Cout, bias, 0, Y, 0, 0, Y, y_off, ldy, 0);
#define STORE_PX(i)                                         \
  if (q0 + i < M) {                                         \
    const size_t opix = out_pixel(q0 + i, sa, sb, H, W, K); \
    STORE_ACCS(i)                                           \
  }

// Global size (pixel blocks of PX, K*K*ceil(Cout / (16*NV)) column blocks), padded to the local
// size; work-items past the end return at once.
__kernel void conv_transpose_cpu(CONVT_ARGS) {
  const int q0 = get_global_id(0) * PX;
  const int blocks = (Cout + 16 * NV - 1) / (16 * NV);  // column blocks per sub-pixel
  const int sub = get_global_id(1) / blocks;
  const int c0 = (get_global_id(1) - sub * blocks) * (16 * NV);
  if (q0 >= M || sub >= K * K) return;
  const int sa = sub / K, sb = sub - sa * K;
  // Pixels past M repeat the last one: computed, never stored (no branches in the loop).
#define PTR(i) __global const store_t* p##i = X + x_off + (size_t)min(q0 + i, M - 1) * ldx;
  FOR_PX(PTR)
  FOR_PX(DECL)
  __global const store_t* wp = Wt + (size_t)((sub * ldt + c0) / BW) * Cin * BW;
  for (int r = 0; r < Cin; ++r) {
    LOADW
    wp += BW;
    FOR_PX(STEP)
  }
  FOR_PX(STORE_PX)
}
#undef PTR

#ifdef TM
// Local size must be (TN / WN, TM / WM).
__kernel __attribute__((reqd_work_group_size(TN / WN, TM / WM, 1))) void conv_transpose_tiled(
    CONVT_ARGS) {
  __local float As[TK][TM + 1];  // +1: stores run along kk, this avoids bank conflicts
  __local float Bs[TK][TN];
  const int tx = get_local_id(0), ty = get_local_id(1);
  const int tid = ty * (TN / WN) + tx;
  const int threads = (TN / WN) * (TM / WM);
  const int ldb = K * K * ldt;
  const int row0 = get_group_id(1) * TM, col0 = get_group_id(0) * TN;
  __global const store_t* a = X + x_off;
  float acc[WM][WN];
  for (int i = 0; i < WM; ++i)
    for (int j = 0; j < WN; ++j) acc[i][j] = 0.0f;
  for (int k0 = 0; k0 < Cin; k0 += TK) {
    for (int l = tid; l < TM * TK; l += threads) {
      const int m = l / TK, kk = l % TK;
      const int gr = row0 + m, gk = k0 + kk;
      As[kk][m] = (gr < M && gk < Cin) ? load1(a, (size_t)gr * ldx + gk) : 0.0f;
    }
    for (int l = tid; l < TK * TN; l += threads) {
      const int kk = l / TN, n = l % TN;
      const int gk = k0 + kk, gc = col0 + n;
      Bs[kk][n] =
          (gk < Cin && gc < ldb) ? load1(Wt, ((size_t)(gc / BW) * Cin + gk) * BW + gc % BW) : 0.0f;
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    for (int q = 0; q < TK; ++q) {
      float av[WM], bv[WN];
      for (int i = 0; i < WM; ++i) av[i] = As[q][ty + i * (TM / WM)];
      for (int j = 0; j < WN; ++j) bv[j] = Bs[q][tx + j * (TN / WN)];
      for (int i = 0; i < WM; ++i)
        for (int j = 0; j < WN; ++j) acc[i][j] = fma(av[i], bv[j], acc[i][j]);
    }
    barrier(CLK_LOCAL_MEM_FENCE);
  }
  for (int j = 0; j < WN; ++j) {
    const int col = col0 + tx + j * (TN / WN);
    const int sub = col / ldt, o = col - sub * ldt;
    if (sub >= K * K || o >= Cout) continue;
    const int sa = sub / K, sb = sub - sa * K;
    for (int i = 0; i < WM; ++i) {
      const int p = row0 + ty + i * (TM / WM);
      if (p >= M) continue;
      store_epilogue1(acc[i][j], o, out_pixel(p, sa, sb, H, W, K), bias, 0, Y, 0, 0, Y, y_off,
                      ldy, 0);
    }
  }
}
#endif
