// Square-kernel 2-D convolution over channels-last activations as an implicit GEMM (no im2col
// buffer): the reduction index is r = (ky*K + kx)*Cin + ci, so for one tap the reduction over
// input channels is contiguous both in the input pixel and in the packed weight, and with
// Cin == ldx (the input is not a channel slice) a whole kernel row (kx, ci) is one contiguous run.
//
//   Y[n, oy, ox, y_off + o] = R[n, oy, ox, r_off + o] + act(bias[o] +
//       sum_{ky, kx, ci} X[n, oy*S - P + ky, ox*S - P + kx, x_off + ci] * Wt[(ky*K + kx)*Cin + ci,
//       o])
//
// with zero padding outside the image. The [K*K*Cin, ldw] weight matrix (repacked on the host
// from PyTorch's [Cout, Cin, K, K], columns zero-padded to ldw, a multiple of BW = 16*NV) is
// stored in column panels of BW: element (r, o) at ((o / BW)*K*K*Cin + r)*BW + o % BW, so one
// work-item's weights are one contiguous stream. bias is zero-padded to ldw.
// The epilogue comes with the flags `epi` (built with -DEPI_RUNTIME; kernels/common.cl): bias,
// residual, activation. Absent operands are passed as any valid buffer and never read.
//
// Two variants of the same contract:
//  - conv2d_cpu: for CPU drivers (PoCL). One work-item computes PX (2 to 8) neighbouring output
//    pixels of one row times 16*NV output channels in PX*NV *named* float16 accumulators (arrays
//    of vectors spill). Taps whose row is outside the image are skipped; taps whose column is
//    outside point that pixel at `zeros` (Cin zeros), so the inner loop has no branches. No local
//    memory, no barriers.
//  - conv2d_tiled: for GPUs, the GEMM tiling of kernels/gemm.cl with the A tile gathered from the
//    input (zero outside the image): a work-group computes TM pixels x TN channels through local
//    tiles of TK reduction steps; each work-item owns WM x WN results.

// NV and PX come from the launcher (host/ops/conv2d.cpp): the micro-kernel in kernels/common.cl,
// read before this file, is defined from them.
#if !defined(NV) || !defined(PX)
#error "conv2d.cl needs -DNV (float16 vectors of channels) and -DPX (pixels) per work-item"
#endif

#define BW (16 * NV)

#define CONV_ARGS                                                                             \
  int N, int H, int W, int Cin, int Ho, int Wo, int Cout, int K, int S, int P,                \
      __global const store_t *X, int x_off, int ldx, __global const store_t *Wt, int ldw,     \
      __global const store_t *bias, __global const store_t *zeros, __global const store_t *R, \
      int r_off, int ldr, __global store_t *Y, int y_off, int ldy, int epi

// FOR_PX(M), the PX pixels of a work-item: kernels/common.cl, beside the micro-kernel.

// Finishes pixel i's channels through store_epilogue16 (bias, epilogue, residual, channel offset).
#define STORE_VEC(acc, off) \
  store_epilogue16(acc, c0 + off, pix, Cout, bias, 0, R, r_off, ldr, Y, y_off, ldy, epi);
#define STORE_PX(i)                                \
  if (ox0 + i < Wo) {                              \
    const size_t pix = (size_t)row * Wo + ox0 + i; \
    STORE_ACCS(i)                                  \
  }

// Global size (x blocks of PX pixels, channel blocks of 16*NV, N*Ho rows), padded to the local
// size; work-items past the end return at once.
__kernel void conv2d_cpu(CONV_ARGS) {
  const int ox0 = get_global_id(0) * PX;
  const int c0 = get_global_id(1) * (16 * NV);
  const int row = get_global_id(2);  // n*Ho + oy
  if (ox0 >= Wo || c0 >= Cout || row >= N * Ho) return;
  (void)ldw;  // the panel layout steps by BW
  const int n = row / Ho, oy = row - n * Ho;
  // First input column of each pixel. Pixels past Wo repeat the last one: they compute values
  // that are never stored, which keeps the loops free of per-pixel branches.
#define IX(i) const int ix##i = min(ox0 + i, Wo - 1) * S - P;
  FOR_PX(IX)
  FOR_PX(DECL)
  // When every pixel's whole kernel row lies inside the image and the input is not a channel
  // slice, the K taps of a kernel row are one contiguous run of K*Cin values.
  const int ix_last = min(ox0 + PX - 1, Wo - 1) * S - P;  // the last pixel's first column
  const int merged = ldx == Cin && ix0 >= 0 && ix_last + K <= W;
  const int chunks = merged ? 1 : K;
  const int run = merged ? K * Cin : Cin;
  __global const store_t* wpanel = Wt + (size_t)(c0 / BW) * K * K * Cin * BW;
  for (int ky = 0; ky < K; ++ky) {
    const int iy = oy * S - P + ky;
    if (iy < 0 || iy >= H) continue;  // a padding row: contributes nothing
    __global const store_t* xrow = X + x_off + (size_t)(n * H + iy) * W * ldx;
    for (int kx = 0; kx < chunks; ++kx) {
#define PTR(i)                   \
  __global const store_t* p##i = \
      (ix##i + kx >= 0 && ix##i + kx < W) ? xrow + (size_t)(ix##i + kx) * ldx : zeros;
      FOR_PX(PTR)
      __global const store_t* wp = wpanel + (size_t)((ky * K + kx) * Cin) * BW;
      int r = 0;
#ifdef WAFT_HALF
      // Half input: four channels of each pixel converted by one vload_half4, where a scalar
      // vload_half per channel and pixel (load, conversion, broadcast on the FMA ports) cost 4x
      // the float kernel's time.
#define LOADX4(i) const float4 h##i = loadv4(0, p##i + r);
#define STEP_S0(i) STEPV(i, h##i.s0)
#define STEP_S1(i) STEPV(i, h##i.s1)
#define STEP_S2(i) STEPV(i, h##i.s2)
#define STEP_S3(i) STEPV(i, h##i.s3)
      for (; r + 4 <= run; r += 4) {
        FOR_PX(LOADX4) {
          LOADW
          wp += BW;
          FOR_PX(STEP_S0)
        }
        {
          LOADW
          wp += BW;
          FOR_PX(STEP_S1)
        }
        {
          LOADW
          wp += BW;
          FOR_PX(STEP_S2)
        }
        {
          LOADW
          wp += BW;
          FOR_PX(STEP_S3)
        }
      }
#undef LOADX4
#undef STEP_S0
#undef STEP_S1
#undef STEP_S2
#undef STEP_S3
#endif
      for (; r < run; ++r) {
        LOADW
        wp += BW;
        FOR_PX(STEP)
      }
    }
  }
  FOR_PX(STORE_PX)
}
#undef IX
#undef PTR

#ifdef TM
// Local size must be (TN / WN, TM / WM); the host checks that the work-group size is a multiple
// of TK and that TM is a multiple of (work-group size / TK).
#define THREADS ((TN / WN) * (TM / WM))
#define A_LOADS (TM * TK / THREADS)  // A-tile elements each work-item gathers per step
__kernel __attribute__((reqd_work_group_size(TN / WN, TM / WM, 1))) void conv2d_tiled(CONV_ARGS) {
  __local float As[TK][TM + 1];  // +1: the gather stores along kk, this avoids bank conflicts
  __local float Bs[TK][TN];
  (void)zeros;  // the gather tests bounds instead
  const int tx = get_local_id(0), ty = get_local_id(1);
  const int tid = ty * (TN / WN) + tx;
  const int M = N * Ho * Wo, Kred = K * K * Cin;
  const int row0 = get_group_id(1) * TM, col0 = get_group_id(0) * TN;
  // Each work-item gathers a fixed reduction lane kk for A_LOADS pixels of the tile: decode
  // those pixels once. Pixels past M get a row far outside the image, so they read zeros.
  const int kk = tid % TK;
  int pbase[A_LOADS], piy[A_LOADS], pix[A_LOADS];
  for (int i = 0; i < A_LOADS; ++i) {
    const int gm = row0 + tid / TK + i * (THREADS / TK);
    const int g = min(gm, M - 1);
    const int n = g / (Ho * Wo), rem = g - n * (Ho * Wo);
    const int oy = rem / Wo, ox = rem - oy * Wo;
    pbase[i] = n * H;
    piy[i] = gm < M ? oy * S - P : -(1 << 29);
    pix[i] = ox * S - P;
  }
  // (ky, kx, ci) of reduction index k0 + kk, advanced by TK per step without divisions.
  int ci = kk, kx = 0, ky = 0;
  while (ci >= Cin) {
    ci -= Cin;
    if (++kx == K) {
      kx = 0;
      ++ky;
    }
  }
  float acc[WM][WN];
  for (int i = 0; i < WM; ++i)
    for (int j = 0; j < WN; ++j) acc[i][j] = 0.0f;
  for (int k0 = 0; k0 < Kred; k0 += TK) {
    const int rvalid = k0 + kk < Kred;
    for (int i = 0; i < A_LOADS; ++i) {
      const int iy = piy[i] + ky, ix = pix[i] + kx;
      float v = 0.0f;
      if (rvalid && iy >= 0 && iy < H && ix >= 0 && ix < W)
        v = load1(X, x_off + ((size_t)(pbase[i] + iy) * W + ix) * ldx + ci);
      As[kk][tid / TK + i * (THREADS / TK)] = v;
    }
    for (int l = tid; l < TK * TN; l += THREADS) {
      const int kb = l / TN, nb = l % TN;
      const int gk = k0 + kb, gc = col0 + nb;
      Bs[kb][nb] = (gk < Kred && gc < ldw)
                       ? load1(Wt, ((size_t)(gc / BW) * Kred + gk) * BW + gc % BW)
                       : 0.0f;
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
    ci += TK;
    while (ci >= Cin) {
      ci -= Cin;
      if (++kx == K) {
        kx = 0;
        ++ky;
      }
    }
  }
  for (int i = 0; i < WM; ++i) {
    const int m = row0 + ty + i * (TM / WM);
    if (m >= M) continue;
    for (int j = 0; j < WN; ++j) {
      const int o = col0 + tx + j * (TN / WN);
      if (o >= Cout) continue;
      store_epilogue1(acc[i][j], o, m, bias, 0, R, r_off, ldr, Y, y_off, ldy, epi);
    }
  }
}
#endif
