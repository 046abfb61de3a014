// Multi-head self-attention, softmax(q k^T / 8) v with head dimension 64, flash-style: the
// T x T scores never reach global memory; each query keeps a running maximum m, a running sum
// l of exp(s - m) and an output accumulator rescaled by exp(m_old - m_new) when m grows.
//
// qkv is the fused projection [B, T, 3D] (channels-last rows): channels [0, D) are q,
// [D, 2D) k, [2D, 3D) v, each holding heads = D / 64 contiguous 64-wide chunks. The output
// [B, T, D] is head-major (head h at channels h*64..h*64+63), ready for the proj GEMM.
// The 1/8 scale is a power of two, so scaling q or the scores rounds identically (the tiled
// variant); the CPU variant scales q by log2(e) / 8 for its base-2 softmax.
//
// Two variants of the same contract:
//  - attention_pack + attention_cpu: for CPU drivers (PoCL). attention_pack copies each head's
//    keys, transposed in blocks of 16 (16 keys' d-th components are one vload16), and values
//    into contiguous per-head arrays, so that the attention proper streams them sequentially
//    (reading them in place, 64 d-rows or 4.6 KB-strided rows at once, defeated the hardware
//    prefetchers: 1.7x slower). attention_cpu is described above it. No local memory, no
//    barriers, a few named vector accumulators. Where the GEMM and the attention are both
//    CPU-style, the network's q|k|v projection writes those layouts itself (kernels/gemm.cl,
//    QKV_PACK; ops::qkv_attention); attention_pack serves ops::attention on a given qkv tensor.
//  - attention_tiled: for GPUs. A work-group of BQ work-items (one query each) per (query
//    block, head, sample); blocks of BK keys and values are staged in local memory and read by
//    every work-item at the same address (broadcast).

#define HEAD_DIM 64
#define SCALE 0.125f
// attention_cpu's scores are in base 2 (exp2_nonpos16): 1/8 * log2(e).
#define SCALE_LOG2E 0.18033688011112042f

// Per-head copies that attention_cpu streams sequentially (Tp = T rounded up to a multiple of
// 16 * KV; entries past T are zeros):
//   kt[bh][j / 16][d][j % 16] = k[b, j, h*64 + d]   (16 keys' d-th components contiguous)
//   vp[bh][j][d]              = v[b, j, h*64 + d]
// with bh = b * heads + h. One work-item per (16 keys, bh): its 16 key rows (4 KiB) stay in the
// cache while it gathers the 64 columns, and every write is a whole contiguous vector (one
// work-item per (16 keys, d) wrote each value row one float at a time: 1.5 ms, twice the copy
// time, for a 2,040-token ViT-S layer at 544x960).
__kernel void attention_pack(int T, int Tp, int D, int heads, __global const store_t* qkv,
                             __global store_t* kt, __global store_t* vp) {
  const int j0 = get_global_id(0) * 16;
  const int bh = get_global_id(1);
  if (j0 >= Tp) return;
  const int b = bh / heads, h = bh % heads;
  const size_t ld = 3 * (size_t)D;
  __global const store_t* ksrc = qkv + (size_t)b * T * ld + D + h * HEAD_DIM;
  __global const store_t* vsrc = ksrc + D;
  __global store_t* vdst = vp + ((size_t)bh * Tp + j0) * HEAD_DIM;
  for (int jj = 0; jj < 16; ++jj) {
    const int j = j0 + jj;
    for (int c = 0; c < HEAD_DIM; c += 16)
      storev16(j < T ? loadv16(0, vsrc + j * ld + c) : (float16)(0.0f), 0,
               vdst + jj * HEAD_DIM + c);
  }
  // Keys in 4 x 4 blocks: four keys' float4 of four components, transposed by unpack and
  // move shuffles into four components' float4 of four keys. Gathering each component's 16
  // keys one float at a time into a private array and reloading it as a vector (a store-to-load
  // forwarding stall each time) made the pack 1.6 ms, twice the copy time of its bytes, for the
  // encoder's 2 x 2,041 tokens at 544x960 (Zen 3).
  __global store_t* kdst = kt + ((size_t)bh * (Tp / 16) + j0 / 16) * HEAD_DIM * 16;
  const int nj = min(16, T - j0);  // keys of this block that exist (0 in the padding)
  for (int jb = 0; jb < 16; jb += 4) {
    __global const store_t* k0 = ksrc + (size_t)(j0 + jb) * ld;
    for (int d = 0; d < HEAD_DIM; d += 4) {
      const float4 a = jb < nj ? loadv4(0, k0 + d) : (float4)(0.0f);
      const float4 b = jb + 1 < nj ? loadv4(0, k0 + ld + d) : (float4)(0.0f);
      const float4 c = jb + 2 < nj ? loadv4(0, k0 + 2 * ld + d) : (float4)(0.0f);
      const float4 e = jb + 3 < nj ? loadv4(0, k0 + 3 * ld + d) : (float4)(0.0f);
      const float4 ab_lo = (float4)(a.s0, b.s0, a.s1, b.s1);
      const float4 ab_hi = (float4)(a.s2, b.s2, a.s3, b.s3);
      const float4 ce_lo = (float4)(c.s0, e.s0, c.s1, e.s1);
      const float4 ce_hi = (float4)(c.s2, e.s2, c.s3, e.s3);
      __global store_t* o = kdst + d * 16 + jb;
      storev4((float4)(ab_lo.s01, ce_lo.s01), 0, o);
      storev4((float4)(ab_lo.s23, ce_lo.s23), 0, o + 16);
      storev4((float4)(ab_hi.s01, ce_hi.s01), 0, o + 32);
      storev4((float4)(ab_hi.s23, ce_hi.s23), 0, o + 48);
    }
  }
}

// attention_cpu's softmax takes exp2_nonpos16 (kernels/common.cl) of score - running maximum
// <= 0 (-inf for masked keys), in base 2: the kernel folds log2(e) into the queries' scale, so
// that no ln 2 range reduction is needed. Masked keys get 2^-126 instead of 0, which changes
// nothing: the running sum holds the maximum's 2^0 = 1, to which 2^-126 rounds away, and phase B
// below reads no value past the last key. The clamp and the block maxima below are comparisons
// and selects, which x86 does in one vmaxps, where fmax's NaN rule added a compare and a blend
// per vector (PoCL). A NaN score is ignored by the maxima and stays NaN in the exponential, so
// that its query's output is NaN, as in PyTorch.

// attention_cpu: per work-item NQ sub-blocks of QB queries (QB = 4, 6, 8 or 12, a build option;
// 24 queries in all, below) of one head, keys in blocks of KB (below), each block and sub-block
// in two phases, each a register-blocked product like the GEMM micro-kernel
// (kernels/gemm.cl): QB x (16 * KV) accumulators, KV vector loads and QB
// broadcasts per step, so that loads do not outnumber FMAs (QB = 4, KV = 1 issued 5 loads per
// 4 FMAs). QB * KV accumulators + KV operands must fit the vector registers (AVX-512: 32,
// AVX2: 16 of half the width): the tuner picks among those that do (host/ops/attention.cpp).
//  A. scores of QB queries x KB keys, 16 * KV keys at a time (entries of the pre-scaled private
//     queries broadcast, 16 keys' d-th components one vload16 of kt); masked, and turned into
//     probabilities (in base 2, exp2_nonpos16) with the block's new running maxima, into
//     the private array p.
//  B. o = o * alpha + p @ v, 16 * KV output channels at a time: QB x KV accumulators loaded
//     from the private array o, KV vload16 of v per key.
// Both inner loops are unrolled 4 times (`#pragma unroll`: a hint that Clang-based compilers and
// NVIDIA's take, and others ignore as an unknown pragma). PoCL's LLVM had left them rolled: at
// QB = 6 an iteration is 12 FMAs among some 24 instructions, and the loop's own counting and
// addressing kept the FMA pipes from filling. Zen 3, `waft-bench-ops attention 1 8160 384`,
// 5 paired rounds: +1 % to +17 %, median +12 % (unrolled 2 or 8 times: 4-6 % below 4 times).
#ifndef QB
#define QB 4
#endif
#ifndef KV
#define KV 1
#endif
// Sub-blocks of QB queries per work-item (the host's -DNQ: 24 queries in all, so 6 at QB = 4,
// 4 at QB = 6, 3 at QB = 8, 2 at QB = 12). Each block of keys and values (1.5 MiB / QB of
// floats: 256 KiB at QB = 6) is fetched once for all the sub-blocks, which reread it from L2
// where it fits (Zen 3: 512 KiB a core). A head's keys and values (1 MiB at 2,040 tokens) do
// not fit that L2, and with one sub-block every 6 queries streamed them all again. Zen 3,
// QB = 6, `waft-bench-ops attention 1 T 384` against one sub-block, paired rounds: median
// +3.7 % at 2,040 tokens (24 rounds), +5.8 % at 8,160 (5), +2 % at 510 (12). Sub-blocks past T
// are skipped. The private arrays come to 24 KiB (p 12, queries and outputs 6 each).
#ifndef NQ
#define NQ 1  // as QB's and KV's defaults: for the programs built for this file's other kernels
#endif
// Keys per block: QB * KB = 3072 probabilities (12 KiB of private memory: KB = 512 at QB = 6),
// so that the per-block work (maxima, rescale factors, the outputs' reload and rescale) is
// spread over more keys. Zen 3, QB = 6, `waft-bench-ops attention 1 T 384`, measured with one
// sub-block, 10-12 paired rounds, median speed against KB = 128: 512 +8 % at 2,040 tokens,
// +10 % at 510; 256 +8 % / +7 %; 1024 no better than 512.
#define KB (3072 / QB)
#define KSTEP (16 * KV)
#if KB % KSTEP != 0
#error "KB must be a multiple of the key step 16 * KV"
#endif

#if QB == 4
#define FOR_Q(X) X(0) X(1) X(2) X(3)
#elif QB == 6
#define FOR_Q(X) X(0) X(1) X(2) X(3) X(4) X(5)
#elif QB == 8
#define FOR_Q(X) X(0) X(1) X(2) X(3) X(4) X(5) X(6) X(7)
#elif QB == 12
#define FOR_Q(X) X(0) X(1) X(2) X(3) X(4) X(5) X(6) X(7) X(8) X(9) X(10) X(11)
#else
#error "QB must be 4, 6, 8 or 12"
#endif
#if KV == 1
#define KV1(x)
#elif KV == 2
#define KV1(x) x
#else
#error "KV must be 1 or 2"
#endif

// q_ld: values a row of qkv, whose first D channels are the queries (3D for a whole q|k|v row,
// D where the projection packed the keys and values and stored the queries alone).
__kernel void attention_cpu(int T, int Tp, int D, int heads, __global const store_t* qkv,
                            int q_ld, __global const store_t* kt, __global const store_t* vp,
                            __global store_t* out) {
  const int i0 = get_global_id(0) * (QB * NQ);
  const int h = get_global_id(1);
  const int b = get_global_id(2);
  if (i0 >= T) return;
  const int nsb = min(NQ, (T - i0 + QB - 1) / QB);
  const size_t ld = q_ld;
  __global const store_t* rows = qkv + (size_t)b * T * ld;
  // Running maxima and sums of the work-item's NQ * QB queries, kept between key blocks.
  float ms[NQ * QB], ls[NQ * QB];
  for (int q = 0; q < NQ * QB; ++q) {
    ms[q] = -INFINITY;
    ls[q] = 0.0f;
  }
  __global const store_t* kth = kt + (size_t)(b * heads + h) * HEAD_DIM * Tp;
  __global const store_t* vh = vp + (size_t)(b * heads + h) * HEAD_DIM * Tp;
  // Private arrays aligned to whole vectors and written as float16 lvalues: PoCL's vstore16
  // into a float array was four 16-byte stores each.
  float p[QB * KB] __attribute__((aligned(64)));               // probabilities, [query][key]
  float os[NQ * QB * HEAD_DIM] __attribute__((aligned(64)));  // outputs, [query][channel]
#define PV(off) (*(float16*)(p + (off)))
#define OV(off) (*(float16*)(o + (off)))
  const int16 lane = (int16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  // Queries converted (from half storage) and scaled once, into private floats, so that the
  // score loop has no multiply: by log2(e) / 8, scores in base 2 for exp2_nonpos16 (the
  // product rounds once more than q/8 alone: 6e-8 of a score, 2^-24 relative). Queries past T
  // repeat the last one; their results are not stored.
  float qs[NQ * QB * HEAD_DIM] __attribute__((aligned(64)));
  for (int q = 0; q < NQ * QB; ++q) {
    __global const store_t* qrow = rows + min(i0 + q, T - 1) * ld + h * HEAD_DIM;
    for (int d = 0; d < HEAD_DIM; d += 16)
      *(float16*)(qs + q * HEAD_DIM + d) = loadv16(0, qrow + d) * SCALE_LOG2E;
  }
#define QELEM(i, d) qf[i * HEAD_DIM + (d)]

  for (int j0 = 0; j0 < T; j0 += KB) {
    const int nk = min(KB, T - j0);
    // The block's keys and values serve the sub-blocks of QB queries in turn (those with a
    // query below T: the last work-item's may not all have one).
    for (int sb = 0; sb < nsb; ++sb) {
      const float* qf = qs + sb * QB * HEAD_DIM;
      float* o = os + sb * QB * HEAD_DIM;
#define MDECL(i) float m##i = ms[sb * QB + i], l##i = ls[sb * QB + i], alpha##i;
      FOR_Q(MDECL)
      // Phase A: raw scores into p, block maxima in bm. kt is padded with zero keys to Tp, a
      // multiple of 16 * KV (the host's choice), so every vector read is inside this head's keys.
#define BMDECL(i) float16 bm##i = (float16)(-INFINITY);
      FOR_Q(BMDECL)
      for (int jb = 0; jb < nk; jb += KSTEP) {
#define SDECL(i) float16 s##i = (float16)(0.0f); KV1(float16 t##i = (float16)(0.0f);)
        FOR_Q(SDECL)
        __global const store_t* kp = kth + (j0 + jb) * HEAD_DIM;
#pragma unroll 4
        for (int d = 0; d < HEAD_DIM; ++d) {
          const float16 k = loadv16(d, kp);
          KV1(const float16 k2 = loadv16(d, kp + 16 * HEAD_DIM);)
#define SFMA(i)                                 \
  {                                             \
    const float16 qd = (float16)QELEM(i, d);    \
    s##i = fma(qd, k, s##i);                    \
    KV1(t##i = fma(qd, k2, t##i);)              \
  }
          FOR_Q(SFMA)
        }
        // Keys past T (zero padding of kt) get -inf, so probability exactly 0; only the last
        // step of the last block has any.
        if (j0 + jb + KSTEP > T) {
          const int16 valid = lane + (j0 + jb) < T;
          KV1(const int16 valid2 = lane + (j0 + jb + 16) < T;)
#define SMASK(i)                                         \
  s##i = select((float16)(-INFINITY), s##i, valid); \
  KV1(t##i = select((float16)(-INFINITY), t##i, valid2);)
          FOR_Q(SMASK)
        }
#define SSTORE(i)                \
  bm##i = (s##i > bm##i ? s##i : bm##i);     \
  PV(i * KB + jb) = s##i;        \
  KV1(bm##i = (t##i > bm##i ? t##i : bm##i); PV(i * KB + jb + 16) = t##i;)
        FOR_Q(SSTORE)
      }
      // Online softmax: new maxima, rescale factors, probabilities in place. Entries of p past
      // nk (up to the last KSTEP boundary) hold -inf scores: probability 0.
      const int nkp = (nk + KSTEP - 1) / KSTEP * KSTEP;
#define SOFTMAX(i)                                             \
  {                                                            \
    const float mn = fmax(m##i, hmax16(bm##i));                \
    alpha##i = exp2(m##i - mn);                                \
    float16 sum = (float16)(0.0f);                             \
    for (int jb = 0; jb < nkp; jb += 16) {                     \
      const float16 e = exp2_nonpos16(PV(i * KB + jb) - mn);   \
      sum += e;                                                \
      PV(i * KB + jb) = e;                                     \
    }                                                          \
    l##i = fma(l##i, alpha##i, hsum16(sum));                   \
    m##i = mn;                                                 \
  }
      FOR_Q(SOFTMAX)
      // Phase B: o = o * alpha + p @ v, 16 * KV channels at a time.
      for (int c = 0; c < HEAD_DIM; c += 16 * KV) {
#define ALOAD(i)                                                                         \
  float16 a##i = j0 == 0 ? (float16)(0.0f) : OV(i * HEAD_DIM + c) * alpha##i; \
  KV1(float16 b##i = j0 == 0 ? (float16)(0.0f) : OV(i * HEAD_DIM + c + 16) * alpha##i;)
        FOR_Q(ALOAD)
        __global const store_t* vc = vh + c;
#pragma unroll 4
        for (int jj = 0; jj < nk; ++jj) {
          const float16 v = loadv16(0, vc + (j0 + jj) * HEAD_DIM);
          KV1(const float16 v2 = loadv16(0, vc + (j0 + jj) * HEAD_DIM + 16);)
#define AFMA(i)                                \
  {                                            \
    const float16 pj = (float16)p[i * KB + jj]; \
    a##i = fma(pj, v, a##i);                   \
    KV1(b##i = fma(pj, v2, b##i);)             \
  }
          FOR_Q(AFMA)
        }
#define ASTORE(i)        \
  OV(i * HEAD_DIM + c) = a##i; \
  KV1(OV(i * HEAD_DIM + c + 16) = b##i;)
        FOR_Q(ASTORE)
      }
#define MSAVE(i)          \
  ms[sb * QB + i] = m##i; \
  ls[sb * QB + i] = l##i;
      FOR_Q(MSAVE)
    }
  }
  for (int q = 0; q < NQ * QB && i0 + q < T; ++q) {
    __global store_t* orow = out + ((size_t)b * T + i0 + q) * D + h * HEAD_DIM;
    const float r = 1.0f / ls[q];
    for (int c = 0; c < HEAD_DIM; c += 16)
      storev16(*(float16*)(os + q * HEAD_DIM + c) * r, 0, orow + c);
  }
#undef QELEM
#undef MDECL
#undef BMDECL
#undef SDECL
#undef SFMA
#undef SSTORE
#undef SMASK
#undef PV
#undef OV
#undef SOFTMAX
#undef ALOAD
#undef AFMA
#undef ASTORE
#undef MSAVE
}

#ifdef BQ
// Local size must be (BQ, 1, 1); global (round_up(T, BQ), heads, B).
__kernel __attribute__((reqd_work_group_size(BQ, 1, 1))) void attention_tiled(
    int T, int D, __global const store_t* qkv, __global store_t* out) {
  __local float Ks[BK][HEAD_DIM];
  __local float Vs[BK][HEAD_DIM];
  const int lid = get_local_id(0);
  const int qi = get_group_id(0) * BQ + lid;
  const int h = get_group_id(1), b = get_group_id(2);
  const size_t ld = 3 * (size_t)D;
  __global const store_t* rows = qkv + (size_t)b * T * ld;
  __global const store_t* qr = rows + min(qi, T - 1) * ld + h * HEAD_DIM;
  float q[HEAD_DIM], o[HEAD_DIM];
  for (int d = 0; d < HEAD_DIM; ++d) {
    q[d] = load1(qr, d) * SCALE;
    o[d] = 0.0f;
  }
  float m = -INFINITY, l = 0.0f;
  for (int j0 = 0; j0 < T; j0 += BK) {
    barrier(CLK_LOCAL_MEM_FENCE);  // every work-item is done with the previous block
    // Consecutive work-items load consecutive channels of a row (coalesced).
    for (int e = lid; e < BK * HEAD_DIM; e += BQ) {
      const int jj = e / HEAD_DIM, d = e % HEAD_DIM, j = j0 + jj;
      float kv = 0.0f, vv = 0.0f;
      if (j < T) {
        kv = load1(rows, j * ld + D + h * HEAD_DIM + d);
        vv = load1(rows, j * ld + 2 * D + h * HEAD_DIM + d);
      }
      Ks[jj][d] = kv;
      Vs[jj][d] = vv;
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    const int nk = min(BK, T - j0);
    float s[BK];
    float mn = m;
    for (int jj = 0; jj < BK; ++jj) {
      float acc = 0.0f;
      for (int d = 0; d < HEAD_DIM; ++d) acc = fma(q[d], Ks[jj][d], acc);
      s[jj] = jj < nk ? acc : -INFINITY;
      mn = fmax(mn, s[jj]);
    }
    const float alpha = exp(m - mn);
    l *= alpha;
    for (int d = 0; d < HEAD_DIM; ++d) o[d] *= alpha;
    for (int jj = 0; jj < BK; ++jj) {
      const float p = exp(s[jj] - mn);
      l += p;
      for (int d = 0; d < HEAD_DIM; ++d) o[d] = fma(p, Vs[jj][d], o[d]);
    }
    m = mn;
  }
  if (qi < T) {
    __global store_t* orow = out + ((size_t)b * T + qi) * D + h * HEAD_DIM;
    const float r = 1.0f / l;
    for (int d = 0; d < HEAD_DIM; ++d) store1(orow, d, o[d] * r);
  }
}
#endif
