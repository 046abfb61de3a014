// GEMM for linear layers and 1x1 convolutions over channels-last activations:
//   C[m, c_off + j] = R[m, r_off + j] + scale[j] * act(sum_k A[m, a_off + k] * B[k, j] + bias[j])
// A is [M, lda] row-major (activations). B holds the weights repacked at load time from
// PyTorch's [out, in]: for gemm_tiled [K, ldb] row-major, zero-padded to ldb = a multiple of 32
// columns; for gemm_cpu in column panels [ceil(N/CN)][K][CN] (ldb = CN). Bias and scale are
// zero-padded to a multiple of 32.
// The epilogue is chosen at build time: HAS_BIAS, HAS_SCALE, HAS_RES (0/1) and ACT (ACT_*).
// Absent operands are passed as any valid buffer and never read.
//
// Two variants of the same contract:
//  - gemm_cpu: for CPU drivers (PoCL). One work-item computes RM rows x 16*CB columns in
//    *named* float16 accumulators (arrays of vectors spill to the stack), B rows are read with
//    vload16, no local memory and no barriers (PoCL splits kernels at barriers and saves live
//    values to memory).
//  - gemm_tiled: for GPUs. A work-group computes a TM x TN tile through local-memory tiles of
//    TK columns of A and TK rows of B; each work-item owns WM x WN results spread with stride
//    TM/WM, TN/WN so that neighbouring work-items touch neighbouring addresses.

#ifndef HAS_BIAS
#define HAS_BIAS 0
#endif
#ifndef HAS_SCALE
#define HAS_SCALE 0
#endif
#ifndef HAS_RES
#define HAS_RES 0
#endif
#ifndef ACT
#define ACT ACT_NONE
#endif

#define GEMM_ARGS                                                                             \
  int M, int N, int K, __global const float *A, int a_off, int lda, __global const float *B,  \
      int ldb, __global const float *bias, __global const float *scale, __global const float *R, \
      int r_off, int ldr, __global float *C, int c_off, int ldc

inline float epilogue1(float v, int j, __global const float* bias, __global const float* scale) {
#if HAS_BIAS
  v += bias[j];
#endif
  v = apply_act(v, ACT);
#if HAS_SCALE
  v *= scale[j];
#endif
  return v;
}

// Finishes 32 columns [c0, c0+32) of one row. Vector path when all 32 are inside N.
inline void store_row32(float16 x, float16 y, int row, int c0, int N,
                        __global const float* bias, __global const float* scale,
                        __global const float* R, int r_off, int ldr, __global float* C, int c_off,
                        int ldc) {
  __global float* crow = C + c_off + (size_t)row * ldc + c0;
  if (c0 + 32 <= N) {
#if HAS_BIAS
    x += vload16(0, bias + c0);
    y += vload16(0, bias + c0 + 16);
#endif
    x = apply_act16(x, ACT);
    y = apply_act16(y, ACT);
#if HAS_SCALE
    x *= vload16(0, scale + c0);
    y *= vload16(0, scale + c0 + 16);
#endif
#if HAS_RES
    __global const float* rrow = R + r_off + (size_t)row * ldr + c0;
    x += vload16(0, rrow);
    y += vload16(0, rrow + 16);
#endif
    vstore16(x, 0, crow);
    vstore16(y, 0, crow + 16);
  } else {
    float t[32];
    vstore16(x, 0, t);
    vstore16(y, 0, t + 16);
    for (int j = 0; j < N - c0; ++j) {
      float v = epilogue1(t[j], c0 + j, bias, scale);
#if HAS_RES
      v += R[r_off + (size_t)row * ldr + c0 + j];
#endif
      crow[j] = v;
    }
  }
}

// The same for 16 columns [c0, c0+16).
inline void store_row16(float16 x, int row, int c0, int N, __global const float* bias,
                        __global const float* scale, __global const float* R, int r_off, int ldr,
                        __global float* C, int c_off, int ldc) {
  __global float* crow = C + c_off + (size_t)row * ldc + c0;
  if (c0 + 16 <= N) {
#if HAS_BIAS
    x += vload16(0, bias + c0);
#endif
    x = apply_act16(x, ACT);
#if HAS_SCALE
    x *= vload16(0, scale + c0);
#endif
#if HAS_RES
    x += vload16(0, R + r_off + (size_t)row * ldr + c0);
#endif
    vstore16(x, 0, crow);
  } else {
    float t[16];
    vstore16(x, 0, t);
    for (int j = 0; j < N - c0; ++j) {
      float v = epilogue1(t[j], c0 + j, bias, scale);
#if HAS_RES
      v += R[r_off + (size_t)row * ldr + c0 + j];
#endif
      crow[j] = v;
    }
  }
}


// CPU micro-tile: RM rows (1..8) x 16*CB columns (CB = 1 or 2 float16 vectors per row), picked
// per device so that the accumulators fill the vector registers without spilling (AVX2: 16 x
// 256-bit -> 6 x 16; AVX-512: 32 x 512-bit -> 8 x 32).
#ifndef RM
#define RM 8
#endif
#ifndef CB
#define CB 2
#endif
#define CN (16 * CB)

#if RM > 0
#define IF0(x) x
#else
#define IF0(x)
#endif
#if RM > 1
#define IF1(x) x
#else
#define IF1(x)
#endif
#if RM > 2
#define IF2(x) x
#else
#define IF2(x)
#endif
#if RM > 3
#define IF3(x) x
#else
#define IF3(x)
#endif
#if RM > 4
#define IF4(x) x
#else
#define IF4(x)
#endif
#if RM > 5
#define IF5(x) x
#else
#define IF5(x)
#endif
#if RM > 6
#define IF6(x) x
#else
#define IF6(x)
#endif
#if RM > 7
#define IF7(x) x
#else
#define IF7(x)
#endif
#define FOR_ROWS(M_) IF0(M_(0)) IF1(M_(1)) IF2(M_(2)) IF3(M_(3)) IF4(M_(4)) IF5(M_(5)) IF6(M_(6)) IF7(M_(7))

__kernel void gemm_cpu(GEMM_ARGS) {
  const int c0 = get_global_id(0) * CN;
  const int r0 = get_global_id(1) * RM;
  if (c0 >= N || r0 >= M) return;
  // Rows past M are clamped to the last row: they compute values that are never stored, which
  // keeps the inner loop free of branches.
  __global const float* a = A + a_off;
#define ROWPTR(i) __global const float* a##i = a + (size_t)min(r0 + i, M - 1) * lda;
  FOR_ROWS(ROWPTR)
#define DECL(i) float16 x##i = (float16)(0.0f), y##i = (float16)(0.0f);
  FOR_ROWS(DECL)
  // B in column panels [N/CN][K][CN] (ldb = CN): this work-item's panel is contiguous.
  __global const float* bp = B + (size_t)(c0 / CN) * K * CN;
  for (int k = 0; k < K; ++k) {
    const float16 b0 = vload16(0, bp);
#if CB == 2
    const float16 b1 = vload16(0, bp + 16);
#endif
    bp += ldb;
#if CB == 2
#define STEP(i)                          \
  {                                      \
    const float16 av = (float16)a##i[k]; \
    x##i = fma(av, b0, x##i);            \
    y##i = fma(av, b1, y##i);            \
  }
#else
#define STEP(i)                          \
  {                                      \
    const float16 av = (float16)a##i[k]; \
    x##i = fma(av, b0, x##i);            \
  }
#endif
    FOR_ROWS(STEP)
  }
#if CB == 2
#define STORE(i) \
  if (r0 + i < M) store_row32(x##i, y##i, r0 + i, c0, N, bias, scale, R, r_off, ldr, C, c_off, ldc);
#else
#define STORE(i) \
  if (r0 + i < M) store_row16(x##i, r0 + i, c0, N, bias, scale, R, r_off, ldr, C, c_off, ldc);
#endif
  FOR_ROWS(STORE)
#undef ROWPTR
#undef DECL
#undef STEP
#undef STORE
}

#ifdef TM
// Local size must be (TN / WN, TM / WM).
__kernel __attribute__((reqd_work_group_size(TN / WN, TM / WM, 1))) void gemm_tiled(GEMM_ARGS) {
  __local float As[TK][TM];
  __local float Bs[TK][TN];
  const int tx = get_local_id(0), ty = get_local_id(1);
  const int tid = ty * (TN / WN) + tx;
  const int threads = (TN / WN) * (TM / WM);
  const int row0 = get_group_id(1) * TM, col0 = get_group_id(0) * TN;
  __global const float* a = A + a_off;
  float acc[WM][WN];
  for (int i = 0; i < WM; ++i)
    for (int j = 0; j < WN; ++j) acc[i][j] = 0.0f;
  for (int k0 = 0; k0 < K; k0 += TK) {
    for (int l = tid; l < TM * TK; l += threads) {
      const int m = l / TK, kk = l % TK;
      const int gr = row0 + m, gk = k0 + kk;
      As[kk][m] = (gr < M && gk < K) ? a[(size_t)gr * lda + gk] : 0.0f;
    }
    for (int l = tid; l < TK * TN; l += threads) {
      const int kk = l / TN, n = l % TN;
      const int gk = k0 + kk, gc = col0 + n;
      Bs[kk][n] = (gk < K && gc < ldb) ? B[(size_t)gk * ldb + gc] : 0.0f;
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
      float v = epilogue1(acc[i][j], col, bias, scale);
#if HAS_RES
      v += R[r_off + (size_t)row * ldr + col];
#endif
      C[c_off + (size_t)row * ldc + col] = v;
    }
  }
}
#endif
