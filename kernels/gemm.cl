// GEMM for linear layers and 1x1 convolutions over channels-last activations:
//   C[m, c_off + j] = R[m, r_off + j] + scale[j] * act(sum_k A[m, a_off + k] * B[k, j] + bias[j])
// A is [M, lda] row-major (activations). B holds the weights repacked at load time from
// PyTorch's [out, in]: for gemm_tiled [K, ldb] row-major, zero-padded to ldb = a multiple of 32
// columns; for gemm_cpu in column panels [ceil(N/CN)][K][CN] (ldb = CN). Bias and scale are
// zero-padded to a multiple of 32.
// The epilogue comes with the flags `epi` (built with -DEPI_RUNTIME; kernels/common.cl):
// bias, scale, residual and activation; gemm_cpu's QKV_PACK (a build option) instead stores a
// fused q|k|v projection for the attention (below).
// Absent operands are passed as any valid buffer and never read. scale (layer-scale factors,
// down to 1e-5 and below, which half would keep with a few bits or flush) is float whatever the
// storage.
//
// Two variants of the same contract:
//  - gemm_cpu: for CPU drivers (PoCL). One work-item computes RM rows x 16*CB columns in
//    *named* float16 accumulators (arrays of vectors spill to the stack), B rows are read with
//    vload16, no local memory and no barriers (PoCL splits kernels at barriers and saves live
//    values to memory).
//  - gemm_tiled: for GPUs. A work-group computes a TM x TN tile through local-memory tiles of
//    TK columns of A and TK rows of B; each work-item owns WM x WN results spread with stride
//    TM/WM, TN/WN so that neighbouring work-items touch neighbouring addresses.

#define GEMM_ARGS                                                                                \
  int M, int N, int K, __global const store_t *A, int a_off, int lda, __global const store_t *B, \
      int ldb, __global const store_t *bias, __global const float *scale,                        \
      __global const store_t *R, int r_off, int ldr, __global store_t *C, int c_off, int ldc, \
      int epi

// CPU micro-tile: RM rows (1..12) x 16*CB columns (CB = 1..4 float16 vectors per row), chosen
// per device and per GEMM shape (host/tuning.hpp) so that the RM*CB accumulators, CB weight
// vectors and one broadcast fill the vector registers without spilling (AVX-512 has 32,
// AVX2 16 of half the width) and N needs little padding (48 columns: CB = 3).
#ifndef RM
#define RM 8
#endif
#ifndef CB
#define CB 2
#endif
#define CN (16 * CB)

#if RM > 0
#define R0(x) x
#else
#define R0(x)
#endif
#if RM > 1
#define R1(x) x
#else
#define R1(x)
#endif
#if RM > 2
#define R2(x) x
#else
#define R2(x)
#endif
#if RM > 3
#define R3(x) x
#else
#define R3(x)
#endif
#if RM > 4
#define R4(x) x
#else
#define R4(x)
#endif
#if RM > 5
#define R5(x) x
#else
#define R5(x)
#endif
#if RM > 6
#define R6(x) x
#else
#define R6(x)
#endif
#if RM > 7
#define R7(x) x
#else
#define R7(x)
#endif
#if RM > 8
#define R8(x) x
#else
#define R8(x)
#endif
#if RM > 9
#define R9(x) x
#else
#define R9(x)
#endif
#if RM > 10
#define R10(x) x
#else
#define R10(x)
#endif
#if RM > 11
#define R11(x) x
#else
#define R11(x)
#endif
#if RM > 12
#error "RM must be at most 12"
#endif
#define FOR_ROWS(M_)                                                                        \
  R0(M_(0))                                                                                 \
  R1(M_(1)) R2(M_(2)) R3(M_(3)) R4(M_(4)) R5(M_(5)) R6(M_(6)) R7(M_(7)) R8(M_(8)) R9(M_(9)) \
      R10(M_(10)) R11(M_(11))

// Per-vector pieces of the CB column vectors: V0..V3 expand for the vectors that exist.
#define V0(x) x
#if CB > 1
#define V1(x) x
#else
#define V1(x)
#endif
#if CB > 2
#define V2(x) x
#else
#define V2(x)
#endif
#if CB > 3
#define V3(x) x
#else
#define V3(x)
#endif
#if CB > 4
#error "CB must be at most 4"
#endif

#ifdef QKV_PACK
// The fused q|k|v projection of a ViT block, written for attention_cpu (kernels/attention.cl,
// whose attention_pack documents the layouts and is then not needed): with D = N / 3, columns
// [0, D) are the queries, stored in C as usual; [D, 2D) the keys, into kt[bh][j / 16][d][j % 16];
// [2D, 3D) the values, into vp[bh][j][d]; row m is token j = m % T of sample b = m / T, and
// bh = b * heads + h for the head h of the column. A sample's last token also writes the zeros
// of tokens [T, Tp) in its 16 columns (attention_cpu masks those keys and reads no value past
// T, but no entry it loads is left unwritten). Bias only (the launcher checks): no activation,
// scale or residual.
#define GEMM_CPU_ARGS GEMM_ARGS, int T, int Tp, __global store_t *kt, __global store_t *vp
// The zeros of tokens [T, Tp) in 16 columns of a head's values (vh: the columns' first) or keys
// (kh: component d's), written once a sample by its last token: out of line (WAFT_NOINLINE,
// kernels/common.cl), where inlined they were compiled at each of the micro-kernel's stores.
WAFT_NOINLINE void qkv_pack_value_padding(__global store_t* vh, int T, int Tp) {
  for (int jj = T; jj < Tp; ++jj)
    for (int l = 0; l < 16; ++l) store1(vh, jj * 64 + l, 0.0f);
}
WAFT_NOINLINE void qkv_pack_key_padding(__global store_t* kh, int T, int Tp) {
  for (int jj = T; jj < Tp; ++jj)
    for (int l = 0; l < 16; ++l) store1(kh, (jj / 16) * 1024 + l * 16 + jj % 16, 0.0f);
}
WAFT_INLINE void qkv_pack_store16(float16 v, int c, int m, int N, __global const store_t* bias,
                                  __global store_t* C, int c_off, int ldc, int T, int Tp,
                                  __global store_t* kt, __global store_t* vp, int epi) {
  if (c >= N) return;
  if (EPI_BIAS(epi)) v += loadv16(0, bias + c);
  const int D = N / 3;
  if (c < D) {
    storev16(v, 0, C + c_off + (size_t)m * ldc + c);
    return;
  }
  const int b = m / T, j = m - b * T;
  const bool value = c >= 2 * D;
  const int hc = c - (value ? 2 * D : D);  // channel among the keys' or values' D
  const size_t bh = (size_t)b * (D / 64) + hc / 64;
  const int d = hc % 64;
  if (value) {
    __global store_t* vh = vp + bh * Tp * 64 + d;
    storev16(v, 0, vh + (size_t)j * 64);
    if (j == T - 1) qkv_pack_value_padding(vh, T, Tp);
    return;
  }
  __global store_t* kh = kt + bh * Tp * 64 + d * 16;  // this head's keys, component d
  __global store_t* k = kh + (j / 16) * 1024 + j % 16;
  store1(k, 0, v.s0);
  store1(k, 16, v.s1);
  store1(k, 32, v.s2);
  store1(k, 48, v.s3);
  store1(k, 64, v.s4);
  store1(k, 80, v.s5);
  store1(k, 96, v.s6);
  store1(k, 112, v.s7);
  store1(k, 128, v.s8);
  store1(k, 144, v.s9);
  store1(k, 160, v.sa);
  store1(k, 176, v.sb);
  store1(k, 192, v.sc);
  store1(k, 208, v.sd);
  store1(k, 224, v.se);
  store1(k, 240, v.sf);
  if (j == T - 1) qkv_pack_key_padding(kh, T, Tp);
}
#define STORE16(v, c, row) \
  qkv_pack_store16(v, c, row, N, bias, C, c_off, ldc, T, Tp, kt, vp, epi)
#else
#define GEMM_CPU_ARGS GEMM_ARGS
#define STORE16(v, c, row) \
  store_epilogue16(v, c, row, N, bias, scale, R, r_off, ldr, C, c_off, ldc, epi)
#endif

__kernel void gemm_cpu(GEMM_CPU_ARGS) {
  // Row blocks along dimension 0, within a chunk of rows along dimension 2 when the launcher
  // splits the rows (host/ops/gemm.cpp has the order). The block index is checked before it
  // becomes an int row.
  const size_t row_block = get_global_id(2) * get_global_size(0) + get_global_id(0);
  const int c0 = get_global_id(1) * CN;
  if (c0 >= N || row_block * RM >= (size_t)M) return;
  const int r0 = (int)row_block * RM;
  // Rows past M are clamped to the last row: they compute values that are never stored, which
  // keeps the inner loop free of branches.
  __global const store_t* a = A + a_off;
#define ROWPTR(i) __global const store_t* a##i = a + (size_t)min(r0 + i, M - 1) * lda;
  FOR_ROWS(ROWPTR)
  // The next row block's rows of A, from the work-items of the first column panel: they stream
  // A from memory (those of the later panels find it in cache: the row chunks). The pixel-sized
  // GEMMs with one panel (N <= CN) read each row once, and the hardware prefetchers had left
  // them waiting: the network's 1.05-1.54x faster (32640 x 48 x 144 + GELU 1.44x, 130560 x 16 x
  // 256 1.48x), the ViT shapes unchanged (Zen 5, bench/RESULTS.md, twenty-fifth session).
  // Prefetching in every panel made those 2-18 % slower.
  if (get_global_id(1) == 0 && r0 + RM < M)
    prefetch_bytes(a + (size_t)(r0 + RM) * lda, RM * lda * (int)sizeof(store_t));
#define DECL(i)                                                           \
  V0(float16 x##i = (float16)(0.0f);)                                     \
  V1(float16 y##i = (float16)(0.0f);) V2(float16 z##i = (float16)(0.0f);) \
      V3(float16 w##i = (float16)(0.0f);)
  FOR_ROWS(DECL)
  // B in column panels [N/CN][K][CN] (ldb = CN): this work-item's panel is contiguous.
  __global const store_t* bp = B + (size_t)(c0 / CN) * K * CN;
#define LOADB                                   \
  V0(const float16 b0 = loadv16(0, bp);)        \
  V1(const float16 b1 = loadv16(0, bp + 16);)   \
  V2(const float16 b2 = loadv16(0, bp + 32);)   \
  V3(const float16 b3 = loadv16(0, bp + 48);)   \
  bp += ldb;
#define FMAS(i, a_value)                                                                      \
  {                                                                                           \
    const float16 av = (float16)(a_value);                                                    \
    V0(x##i = fma(av, b0, x##i);)                                                             \
    V1(y##i = fma(av, b1, y##i);) V2(z##i = fma(av, b2, z##i);) V3(w##i = fma(av, b3, w##i);) \
  }
  int k = 0;
#ifdef WAFT_HALF
  // Half A: four k of each row converted by one vload_half4, where one scalar vload_half per
  // element (a load, a conversion and a broadcast, on the ports the FMAs use) cost 2.7x the
  // float kernel's time.
#define LOADA4(i) const float4 h##i = loadv4(0, a##i + k);
#define STEP_S0(i) FMAS(i, h##i.s0)
#define STEP_S1(i) FMAS(i, h##i.s1)
#define STEP_S2(i) FMAS(i, h##i.s2)
#define STEP_S3(i) FMAS(i, h##i.s3)
  for (; k + 4 <= K; k += 4) {
    FOR_ROWS(LOADA4)
    {
      LOADB FOR_ROWS(STEP_S0)
    }
    {
      LOADB FOR_ROWS(STEP_S1)
    }
    {
      LOADB FOR_ROWS(STEP_S2)
    }
    {
      LOADB FOR_ROWS(STEP_S3)
    }
  }
#undef LOADA4
#undef STEP_S0
#undef STEP_S1
#undef STEP_S2
#undef STEP_S3
#endif
#define STEP(i) FMAS(i, load1(a##i, k))
  for (; k < K; ++k) {
    LOADB
    FOR_ROWS(STEP)
  }
#undef LOADB
#undef FMAS
#define STORE(i)                             \
  if (r0 + i < M) {                          \
    V0(STORE16(x##i, c0, r0 + i);)           \
    V1(STORE16(y##i, c0 + 16, r0 + i);)      \
    V2(STORE16(z##i, c0 + 32, r0 + i);)      \
    V3(STORE16(w##i, c0 + 48, r0 + i);)      \
  }
  FOR_ROWS(STORE)
#undef ROWPTR
#undef DECL
#undef STEP
#undef STORE
}
#undef STORE16

#ifdef TM
// Local size must be (TN / WN, TM / WM).
__kernel __attribute__((reqd_work_group_size(TN / WN, TM / WM, 1))) void gemm_tiled(GEMM_ARGS) {
  __local float As[TK][TM];
  __local float Bs[TK][TN];
  const int tx = get_local_id(0), ty = get_local_id(1);
  const int tid = ty * (TN / WN) + tx;
  const int threads = (TN / WN) * (TM / WM);
  const int row0 = get_group_id(1) * TM, col0 = get_group_id(0) * TN;
  __global const store_t* a = A + a_off;
  float acc[WM][WN];
  for (int i = 0; i < WM; ++i)
    for (int j = 0; j < WN; ++j) acc[i][j] = 0.0f;
  for (int k0 = 0; k0 < K; k0 += TK) {
    for (int l = tid; l < TM * TK; l += threads) {
      const int m = l / TK, kk = l % TK;
      const int gr = row0 + m, gk = k0 + kk;
      As[kk][m] = (gr < M && gk < K) ? load1(a, (size_t)gr * lda + gk) : 0.0f;
    }
    for (int l = tid; l < TK * TN; l += threads) {
      const int kk = l / TN, n = l % TN;
      const int gk = k0 + kk, gc = col0 + n;
      Bs[kk][n] = (gk < K && gc < ldb) ? load1(B, (size_t)gk * ldb + gc) : 0.0f;
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    for (int kk = 0; kk < TK; ++kk) {
      float av[WM], bv[WN];
      for (int i = 0; i < WM; ++i) av[i] = As[kk][ty + i * (TM / WM)];
      for (int j = 0; j < WN; ++j) bv[j] = Bs[kk][tx + j * (TN / WN)];
      for (int i = 0; i < WM; ++i)
        for (int j = 0; j < WN; ++j) acc[i][j] = fma(av[i], bv[j], acc[i][j]);
    }
    barrier(CLK_LOCAL_MEM_FENCE);
  }
  for (int i = 0; i < WM; ++i) {
    const int row = row0 + ty + i * (TM / WM);
    if (row >= M) continue;
    for (int j = 0; j < WN; ++j) {
      const int col = col0 + tx + j * (TN / WN);
      if (col >= N) continue;
      store_epilogue1(acc[i][j], col, row, bias, scale, R, r_off, ldr, C, c_off, ldc, epi);
    }
  }
}
#endif
