// Stride-1, pad-1 3x3 convolution over channels-last activations by Winograd F(m x m, 3x3)
// (Lavin & Gray 2016), m = WM = 2, 4 or 6, one fused kernel for CPU drivers (PoCL):
//
//   Y[n, oy, ox, y_off + o] = R[n, oy, ox, r_off + o] + act(bias[o] +
//       sum_{ky, kx, ci} X[n, oy - 1 + ky, ox - 1 + kx, x_off + ci] * w[o, ci, ky, kx])
//
// (zero padding outside the image), computed per m x m output tile from the (m+2)^2 input
// patch d as  A^T [ sum_ci U[., ci, o] (.) (B^T d_ci B) ] A.  U (float whatever the storage: its
// entries reach w/576 at m = 4 and w/8100 at m = 6, below half's normal range) = G w G^T comes
// transformed from the host (in double, then rounded), packed in channel blocks of CN = 16*NV
// columns:
// U[((cb*A2 + xi)*C16 + ci)*CN + o % CN] with xi = i*ALPHA + j the transform-domain element,
// C16 = Cin rounded up to 16 (rows past Cin and columns past Cout are zero).
//
// One work-item takes runs of RM horizontally neighbouring tiles of one tile row, rg runs at a
// time (a group; the last one of a work-item may have fewer); for each group:
//  1. input transform of each run's RM tiles, all input channels, into the run's V (work-group
//     scratch): V[xi][ci/16][r][ci%16], so that the GEMM reads the RM rows of one reduction
//     step from RM neighbouring 64-byte lines;
//  2. per channel block cb and per xi, for each run of the group, a register-blocked GEMM (the
//     gemm_cpu micro-kernel: RM rows x NV *named* float16 accumulators, vload16 rows of U) into
//     the run's M[xi][r][CN]: U's slice for (cb, xi) is read once a group;
//  3. output transform of each run's M with the fused epilogue of conv2d_into.
// V and M stay in the core's caches (a run's V: A2*C16*RM floats, 55 KiB at m = 4, 48 channels,
// RM 8, 72 KiB at m = 6, RM 6; its M: A2*RM*CN floats; rg runs' of them), so the
// transform-domain tensors never go to memory. The scratch is __local memory with work-groups of
// one work-item: PoCL gives each worker thread its own (ordinary, cached) local buffer and no
// barriers are needed.
// On PoCL's CPU devices (-DWAFT_PREFETCH, kernels/common.cl) each tile asks for the next tile's
// new input pixels (into L2: into L1 they pushed the scratch out at 384 channels) and for its
// output lines (owned, and the residual's): both transforms had waited on memory. 136 x 240 x
// 48 with a residual 1.10-1.29x faster alone; in the network the Winograd family took 5 %
// (272x480) and 16 % (544x960) less time (Zen 5, bench/RESULTS.md, twenty-sixth session). U's
// next slice asked for too made it slower: 1-18 % at 48 channels, 13-63 % at 384.
// The epilogue comes with the flags `epi` (built with -DEPI_RUNTIME; kernels/common.cl): bias,
// residual, activation. The run group rg is an argument too (not a build option, which made a
// program per layer: 12 of the network's 40 were Winograd ones).

#ifndef NV
#define NV 3
#endif
#ifndef RM
#define RM 8
#endif
#ifndef WM
#define WM 4
#endif

#if WM == 6
#define ALPHA 8
#elif WM == 4
#define ALPHA 6
#elif WM == 2
#define ALPHA 4
#else
#error "WM must be 2, 4 or 6"
#endif
#define A2 (ALPHA * ALPHA)
#define CN (16 * NV)

// 16 channels at p, of which the first nc exist (zeros past them: padded channels must be
// finite, as they meet the zero rows of U).
inline float16 load_ch(__global const store_t* p, int nc) {
  if (nc >= 16) return loadv16(0, p);
  float t[16];
  for (int j = 0; j < 16; ++j) t[j] = j < nc ? load1(p, j) : 0.0f;
  return vload16(0, t);
}

// 1-D transforms, in place on named vectors, from the Toom-Cook construction on the points 0,
// +-1 and infinity (F(2,3)), with +-2 (F(4,3)) and +-1/2 (F(6,3)), the 1/prod(p_j - p_l)
// factors in G (host side: host/ops/winograd.cpp). Their temporaries are prefixed (bt_, at_):
// the callers' named vectors (d0.., e0.., m0..) come in as arguments.
#if WM == 6
// B^T for F(6,3), rows  [1 0 -21/4 0 21/4 0 -1 0; 0 1 1 -17/4 -17/4 1 1 0;
//   0 -1 1 17/4 -17/4 -1 1 0; 0 1/2 1/4 -5/2 -5/4 2 1 0; 0 -1/2 1/4 5/2 -5/4 -2 1 0;
//   0 2 4 -5/2 -5 1/2 1 0; 0 -2 4 5/2 -5 -1/2 1 0; 0 -1 0 21/4 0 -21/4 0 1]:
// each pair of rows of +-p from its even and odd parts.
#define BT1D(d0, d1, d2, d3, d4, d5, d6, d7)                           \
  {                                                                    \
    const float16 bt_u0 = fma(5.25f, d4 - d2, d0 - d6);                \
    const float16 bt_u7 = fma(5.25f, d3 - d5, d7 - d1);                \
    const float16 bt_e1 = fma(-4.25f, d4, d2 + d6);                    \
    const float16 bt_o1 = fma(-4.25f, d3, d1 + d5);                    \
    const float16 bt_e2 = fma(0.25f, d2, fma(-1.25f, d4, d6));         \
    const float16 bt_o2 = fma(0.5f, d1, fma(-2.5f, d3, 2.0f * d5));    \
    const float16 bt_e3 = fma(4.0f, d2, fma(-5.0f, d4, d6));           \
    const float16 bt_o3 = fma(2.0f, d1, fma(-2.5f, d3, 0.5f * d5));    \
    d0 = bt_u0;                                                        \
    d1 = bt_e1 + bt_o1;                                                \
    d2 = bt_e1 - bt_o1;                                                \
    d3 = bt_e2 + bt_o2;                                                \
    d4 = bt_e2 - bt_o2;                                                \
    d5 = bt_e3 + bt_o3;                                                \
    d6 = bt_e3 - bt_o3;                                                \
    d7 = bt_u7;                                                        \
  }
// A^T = [1 1 1 1 1 1 1 0; 0 1 -1 2 -2 1/2 -1/2 0; 0 1 1 4 4 1/4 1/4 0; 0 1 -1 8 -8 1/8 -1/8 0;
//        0 1 1 16 16 1/16 1/16 0; 0 1 -1 32 -32 1/32 -1/32 1]: 8 values -> 6.
#define AT1D(m0, m1, m2, m3, m4, m5, m6, m7, y0, y1, y2, y3, y4, y5) \
  {                                                                  \
    const float16 at_s1 = m1 + m2, at_d1 = m1 - m2;                  \
    const float16 at_s2 = m3 + m4, at_d2 = m3 - m4;                  \
    const float16 at_s3 = m5 + m6, at_d3 = m5 - m6;                  \
    y0 = m0 + at_s1 + at_s2 + at_s3;                                 \
    y1 = fma(0.5f, at_d3, fma(2.0f, at_d2, at_d1));                  \
    y2 = fma(0.25f, at_s3, fma(4.0f, at_s2, at_s1));                 \
    y3 = fma(0.125f, at_d3, fma(8.0f, at_d2, at_d1));                \
    y4 = fma(0.0625f, at_s3, fma(16.0f, at_s2, at_s1));              \
    y5 = fma(0.03125f, at_d3, fma(32.0f, at_d2, at_d1)) + m7;        \
  }
#elif WM == 4
// B^T for F(4,3):
//   [4 0 -5 0 1 0; 0 -4 -4 1 1 0; 0 4 -4 -1 1 0; 0 -2 -1 2 1 0; 0 2 -1 -2 1 0; 0 4 0 -5 0 1],
// factored (t0 = d4 - 4 d2, t1 = d3 - 4 d1, t2 = d4 - d2, t3 = 2 (d3 - d1)).
#define BT1D(d0, d1, d2, d3, d4, d5)                      \
  {                                                       \
    const float16 t0 = fma(-4.0f, d2, d4);                \
    const float16 t1 = fma(-4.0f, d1, d3);                \
    const float16 t2 = d4 - d2;                           \
    const float16 t3 = 2.0f * (d3 - d1);                  \
    const float16 u0 = fma(4.0f, d0, fma(-5.0f, d2, d4)); \
    const float16 u5 = fma(4.0f, d1, fma(-5.0f, d3, d5)); \
    d0 = u0;                                              \
    d1 = t0 + t1;                                         \
    d2 = t0 - t1;                                         \
    d3 = t2 + t3;                                         \
    d4 = t2 - t3;                                         \
    d5 = u5;                                              \
  }
// A^T = [1 1 1 1 1 0; 0 1 -1 2 -2 0; 0 1 1 4 4 0; 0 1 -1 8 -8 1]: 6 values -> 4.
#define AT1D(m0, m1, m2, m3, m4, m5, y0, y1, y2, y3) \
  {                                                  \
    const float16 s12 = m1 + m2, d12 = m1 - m2;      \
    const float16 s34 = m3 + m4, d34 = m3 - m4;      \
    y0 = m0 + s12 + s34;                             \
    y1 = fma(2.0f, d34, d12);                        \
    y2 = fma(4.0f, s34, s12);                        \
    y3 = fma(8.0f, d34, d12) + m5;                   \
  }
#else
// F(2,3): B^T = [1 0 -1 0; 0 1 1 0; 0 -1 1 0; 0 1 0 -1], A^T = [1 1 1 0; 0 1 -1 -1].
#define BT1D(d0, d1, d2, d3)    \
  {                             \
    const float16 u0 = d0 - d2; \
    const float16 u1 = d1 + d2; \
    const float16 u2 = d2 - d1; \
    const float16 u3 = d1 - d3; \
    d0 = u0;                    \
    d1 = u1;                    \
    d2 = u2;                    \
    d3 = u3;                    \
  }
#define AT1D(m0, m1, m2, m3, y0, y1) \
  {                                  \
    y0 = m0 + m1 + m2;               \
    y1 = m1 - m2 - m3;               \
  }
#endif

#if ALPHA == 8
#define FOR_A(M_) M_(0) M_(1) M_(2) M_(3) M_(4) M_(5) M_(6) M_(7)
#define LIST_A(p) p##0, p##1, p##2, p##3, p##4, p##5, p##6, p##7
#elif ALPHA == 6
#define FOR_A(M_) M_(0) M_(1) M_(2) M_(3) M_(4) M_(5)
#define LIST_A(p) p##0, p##1, p##2, p##3, p##4, p##5
#else
#define FOR_A(M_) M_(0) M_(1) M_(2) M_(3)
#define LIST_A(p) p##0, p##1, p##2, p##3
#endif
#if WM == 6
#define FOR_M(M_) M_(0) M_(1) M_(2) M_(3) M_(4) M_(5)
#define LIST_M(p) p##0, p##1, p##2, p##3, p##4, p##5
#elif WM == 4
#define FOR_M(M_) M_(0) M_(1) M_(2) M_(3)
#define LIST_M(p) p##0, p##1, p##2, p##3
#else
#define FOR_M(M_) M_(0) M_(1)
#define LIST_M(p) p##0, p##1
#endif

// Expands the argument lists before the call (LIST_A(d) is one argument until expanded).
#define APPLY(f, ...) f(__VA_ARGS__)

// Rows (tiles) of the GEMM micro-kernel: M_(r) for r < RM.
#if RM > 0
#define WIF0(x) x
#else
#define WIF0(x)
#endif
#if RM > 1
#define WIF1(x) x
#else
#define WIF1(x)
#endif
#if RM > 2
#define WIF2(x) x
#else
#define WIF2(x)
#endif
#if RM > 3
#define WIF3(x) x
#else
#define WIF3(x)
#endif
#if RM > 4
#define WIF4(x) x
#else
#define WIF4(x)
#endif
#if RM > 5
#define WIF5(x) x
#else
#define WIF5(x)
#endif
#if RM > 6
#define WIF6(x) x
#else
#define WIF6(x)
#endif
#if RM > 7
#define WIF7(x) x
#else
#define WIF7(x)
#endif
#if RM > 8
#error "RM must be 1 to 8"
#endif
#define FOR_RM(M_) \
  WIF0(M_(0)) WIF1(M_(1)) WIF2(M_(2)) WIF3(M_(3)) WIF4(M_(4)) WIF5(M_(5)) WIF6(M_(6)) WIF7(M_(7))

// Global size (work-items along a tile row, tile rows, N); local size (1, 1, 1). Each work-item
// takes `bpw` consecutive runs of RM tiles, rg (1 or more) at a time: runs of tiles that share
// one pass over U (ops::winograd_run_group), so that a slice of U, one channel block and one xi,
// is read from memory once for rg runs and from L1 for the others. scratch: rg * (A2*C16*RM +
// A2*RM*CN) floats.
__kernel void winograd_cpu(int N, int H, int W, int Cin, int Cout, int tiles_x, int bpw,
                           __global const store_t* X, int x_off, int ldx, __global const float* U,
                           __global const store_t* bias, __global const store_t* R, int r_off,
                           int ldr, __global store_t* Y, int y_off, int ldy, int rg, int epi,
                           __local float* scratch) {
  const int ty = get_global_id(1), n = get_global_id(2);
  const int C16 = (Cin + 15) & ~15;
  const int cblocks = (Cout + CN - 1) / CN;
  const int runs = (tiles_x + RM - 1) / RM;
  const int run0 = get_global_id(0) * bpw;
  const int run1 = min(run0 + bpw, runs);
  const size_t v_floats = (size_t)A2 * C16 * RM, m_floats = (size_t)A2 * RM * CN;
  __local float* vs0 = scratch;                          // per run: V[xi][C16/16][RM][16]
  __local float* ms0 = scratch + (size_t)rg * v_floats;  // per run: M[xi][RM][CN]
  const int iy0 = ty * WM - 1;
  for (int run0g = run0; run0g < run1; run0g += rg) {
    const int ng = min(rg, run1 - run0g);  // runs in this group
    // 1. Input transform: per tile of the group's runs and 16 input channels, B^T d B.
    for (int g = 0; g < ng; ++g) {
      const int run = run0g + g;
      __local float* vs = vs0 + g * v_floats;
      for (int r = 0; r < RM; ++r) {
        const int ix0 = (run * RM + r) * WM - 1;
        // The next tile's input pixels that this one does not read (WM columns of ALPHA rows).
        const int next_px = min(WM, W - (ix0 + ALPHA));
        for (int i = 0; i < ALPHA && next_px > 0; ++i) {
          const int iy = iy0 + i;
          if (iy >= 0 && iy < H)
            prefetch_l2_bytes(X + x_off + ((size_t)(n * H + iy) * W + ix0 + ALPHA) * ldx,
                              next_px * ldx * (int)sizeof(store_t));
        }
        for (int c = 0; c < C16; c += 16) {
          const int nc = Cin - c;
          float16 tmp[A2];  // rows transformed
          for (int i = 0; i < ALPHA; ++i) {
            const int iy = iy0 + i;
#define DZ(j) float16 d##j = (float16)(0.0f);
            FOR_A(DZ)
#undef DZ
            if (iy >= 0 && iy < H) {
              __global const store_t* row = X + x_off + (size_t)(n * H + iy) * W * ldx + c;
#define DL(j) \
  if (ix0 + j >= 0 && ix0 + j < W) d##j = load_ch(row + (size_t)(ix0 + j) * ldx, nc);
              FOR_A(DL)
#undef DL
            }
            APPLY(BT1D, LIST_A(d))
#define DS(j) tmp[i * ALPHA + j] = d##j;
            FOR_A(DS)
#undef DS
          }
          for (int j = 0; j < ALPHA; ++j) {
#define DG(i) float16 e##i = tmp[i * ALPHA + j];
            FOR_A(DG)
#undef DG
            APPLY(BT1D, LIST_A(e))
#define DV(i) vstore16(e##i, 0, vs + ((size_t)((i * ALPHA + j) * C16 + c) * RM + r * 16));
            FOR_A(DV)
#undef DV
          }
        }
      }
    }
    for (int cb = 0; cb < cblocks; ++cb) {
      // 2. Per xi and run of the group: [RM tiles x C16] x [C16 x CN] in named accumulators.
      for (int xi = 0; xi < A2; ++xi) {
        __global const float* u_xi = U + (size_t)(cb * A2 + xi) * C16 * CN;
        for (int g = 0; g < ng; ++g) {
          __global const float* up = u_xi;
          __local const float* vp = vs0 + g * v_floats + (size_t)xi * C16 * RM;
          __local float* ms = ms0 + g * m_floats;
#if NV == 1
#define ACC_DECL(r) float16 p0_##r = (float16)(0.0f);
#define ACC_STEP(r)                               \
  {                                               \
    const float16 a = (float16)(vp[r * 16 + kk]); \
    p0_##r = fma(a, b0, p0_##r);                  \
  }
#define ACC_STORE(r) vstore16(p0_##r, 0, ms + (xi * RM + r) * CN);
#elif NV == 2
#define ACC_DECL(r) float16 p0_##r = (float16)(0.0f), p1_##r = p0_##r;
#define ACC_STEP(r)                               \
  {                                               \
    const float16 a = (float16)(vp[r * 16 + kk]); \
    p0_##r = fma(a, b0, p0_##r);                  \
    p1_##r = fma(a, b1, p1_##r);                  \
  }
#define ACC_STORE(r)                            \
  vstore16(p0_##r, 0, ms + (xi * RM + r) * CN); \
  vstore16(p1_##r, 0, ms + (xi * RM + r) * CN + 16);
#elif NV == 3
#define ACC_DECL(r) float16 p0_##r = (float16)(0.0f), p1_##r = p0_##r, p2_##r = p0_##r;
#define ACC_STEP(r)                               \
  {                                               \
    const float16 a = (float16)(vp[r * 16 + kk]); \
    p0_##r = fma(a, b0, p0_##r);                  \
    p1_##r = fma(a, b1, p1_##r);                  \
    p2_##r = fma(a, b2, p2_##r);                  \
  }
#define ACC_STORE(r)                                 \
  vstore16(p0_##r, 0, ms + (xi * RM + r) * CN);      \
  vstore16(p1_##r, 0, ms + (xi * RM + r) * CN + 16); \
  vstore16(p2_##r, 0, ms + (xi * RM + r) * CN + 32);
#else
#error "NV must be 1, 2 or 3"
#endif
          FOR_RM(ACC_DECL)
          for (int c = 0; c < C16; c += 16) {
            for (int kk = 0; kk < 16; ++kk) {
              const float16 b0 = vload16(0, up);
#if NV > 1
              const float16 b1 = vload16(0, up + 16);
#endif
#if NV > 2
              const float16 b2 = vload16(0, up + 32);
#endif
              up += CN;
              FOR_RM(ACC_STEP)
            }
            vp += RM * 16;
          }
          FOR_RM(ACC_STORE)
#undef ACC_DECL
#undef ACC_STEP
#undef ACC_STORE
        }
      }
      // 3. Output transform A^T M A and the epilogue, per tile of the group and 16 output
      // channels.
      for (int g = 0; g < ng; ++g) {
        const int run = run0g + g;
        __local const float* ms = ms0 + g * m_floats;
        for (int r = 0; r < RM; ++r) {
          const int tx = run * RM + r;
          if (tx >= tiles_x) break;
          const int ox0 = tx * WM;
          // The next tile's outputs in this channel block (and their residual).
          const int next_px = min(WM, W - (ox0 + WM));
          for (int i = 0; i < WM && next_px > 0 && ty * WM + i < H; ++i) {
            const size_t pix = (size_t)(n * H + ty * WM + i) * W + ox0 + WM;
            for (int j = 0; j < next_px; ++j) {
              prefetch_write_bytes(Y + y_off + (pix + j) * ldy + cb * CN,
                                   CN * (int)sizeof(store_t));
              if (EPI_RES(epi))
                prefetch_bytes(R + r_off + (pix + j) * ldr + cb * CN, CN * (int)sizeof(store_t));
            }
          }
          for (int v = 0; v < NV; ++v) {
            const int c = cb * CN + v * 16;
            if (c >= Cout) break;
            float16 tmp[ALPHA * WM];  // rows reduced to WM columns
            for (int a = 0; a < ALPHA; ++a) {
#define MG(b) const float16 m##b = vload16(0, ms + ((a * ALPHA + b) * RM + r) * CN + v * 16);
              FOR_A(MG)
#undef MG
#define YD(j) float16 y##j;
              FOR_M(YD)
#undef YD
              APPLY(AT1D, LIST_A(m), LIST_M(y))
#define YS(j) tmp[a * WM + j] = y##j;
              FOR_M(YS)
#undef YS
            }
            for (int j = 0; j < WM; ++j) {
              const int ox = ox0 + j;
              if (ox >= W) break;
#define MG(a) const float16 m##a = tmp[a * WM + j];
              FOR_A(MG)
#undef MG
#define YD(i) float16 y##i;
              FOR_M(YD)
#undef YD
              APPLY(AT1D, LIST_A(m), LIST_M(y))
#define YST(i)                                                                            \
  if (ty * WM + i < H)                                                                    \
    store_epilogue16(y##i, c, (size_t)(n * H + ty * WM + i) * W + ox, Cout, bias, 0, R, r_off, \
                     ldr, Y, y_off, ldy, epi);
              FOR_M(YST)
#undef YST
            }
          }
        }
      }
    }
  }
}
