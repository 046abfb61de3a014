// Helpers shared by every kernel family (prepended to each family's source by the host).
// OpenCL C 1.2 only; extensions are enabled by the families that need them, behind host checks.

// Storage type of every tensor in global memory (activations, weights, scratch). The host builds
// a graph's programs with -DWAFT_HALF for half storage (--precision f16): values are read with
// vload_half* and written with vstore_half* (core OpenCL 1.2, no cl_khr_fp16 needed: half is
// only ever a pointer type here), and all arithmetic stays float. vstore_half rounds in the
// default rounding mode, to nearest even (OpenCL C 1.2 has no way to change it), as the host's
// conversions (host/half.hpp). Kernels touch global tensors only through these macros; local
// and private arrays are always float.
//   load1(p, i)            p[i] as float          store1(p, i, v)        p[i] = v
//   loadv<n>(o, p)         vload<n>(o, p)         storev<n>(v, o, p)     vstore<n>(v, o, p)
#ifdef WAFT_HALF
#define store_t half
#define load1(p, i) vload_half((i), (p))
#define store1(p, i, v) vstore_half((v), (i), (p))
// vload_half<n> / vstore_half<n> need only 2-byte alignment (OpenCL 1.2, 6.12.7), but PoCL 3.1
// turns some of them into aligned vector moves, which fault at the odd offsets of channel slices:
// a vstore_half<n> of a constant vector (tests/test_image.cpp, 41 channels), and on its haswell
// (AVX2) target the vload_half4 of a 41-bin softmax (vmovdqa at a 2-byte-aligned address:
// model: official tiny-s with half storage, on a Zen 3). So the global side goes through
// vload<n> / vstore<n> of the half bits as ushort, which every driver does unaligned (the float
// kernels rely on it), and the conversion through a private vector of at least 16 bytes, whose
// alignment the type guarantees. Constants are still stored with store1 (kernels/image.cl).
#define WAFT_HALF_LOAD(n, tmp_n, sel)                                         \
  inline float##n waft_loadh##n(size_t o, const __global half* p) {           \
    ushort##tmp_n b = (ushort##tmp_n)(0);                                    \
    b sel = vload##n(o, (const __global ushort*)p);                         \
    return vload_half##n(0, (const __private half*)&b);                      \
  }                                                                          \
  inline void waft_storeh##n(float##n v, size_t o, __global half* p) {       \
    ushort##tmp_n b;                                                         \
    vstore_half##n(v, 0, (__private half*)&b);                               \
    vstore##n(b sel, o, (__global ushort*)p);                                \
  }
WAFT_HALF_LOAD(2, 8, .s01)
WAFT_HALF_LOAD(4, 8, .lo)
WAFT_HALF_LOAD(8, 8, )
WAFT_HALF_LOAD(16, 16, )
#undef WAFT_HALF_LOAD
#define loadv2(o, p) waft_loadh2((o), (p))
#define loadv4(o, p) waft_loadh4((o), (p))
#define loadv8(o, p) waft_loadh8((o), (p))
#define loadv16(o, p) waft_loadh16((o), (p))
#define storev2(v, o, p) waft_storeh2((v), (o), (p))
#define storev4(v, o, p) waft_storeh4((v), (o), (p))
#define storev8(v, o, p) waft_storeh8((v), (o), (p))
#define storev16(v, o, p) waft_storeh16((v), (o), (p))
#elif defined(WAFT_WIDE_LOADS)
// PoCL (the host sets WAFT_WIDE_LOADS for its CPU devices, in the families where it was
// measured to help: host/program_cache.hpp, wide_loads_option) builds vload<n> from scalar loads,
// and where the values feed element-wise arithmetic LLVM merged them only into 8-byte pieces:
// an add of two float16 was 16 vmovsd, 8 two-lane vaddps and the shuffles to join them (perf,
// Zen 3). The same accesses as dereferences of vector types whose alignment the typedef lowers
// to a float's are single unaligned vector moves, and as valid at any float address as vload.
#define store_t float
typedef float2 waft_float2u __attribute__((aligned(4)));
typedef float4 waft_float4u __attribute__((aligned(4)));
typedef float8 waft_float8u __attribute__((aligned(4)));
typedef float16 waft_float16u __attribute__((aligned(4)));
#define load1(p, i) ((p)[i])
#define store1(p, i, v) ((p)[i] = (v))
#define loadv2(o, p) (*(const __global waft_float2u*)((p) + 2 * (size_t)(o)))
#define loadv4(o, p) (*(const __global waft_float4u*)((p) + 4 * (size_t)(o)))
#define loadv8(o, p) (*(const __global waft_float8u*)((p) + 8 * (size_t)(o)))
#define loadv16(o, p) (*(const __global waft_float16u*)((p) + 16 * (size_t)(o)))
#define storev2(v, o, p) (*(__global waft_float2u*)((p) + 2 * (size_t)(o)) = (v))
#define storev4(v, o, p) (*(__global waft_float4u*)((p) + 4 * (size_t)(o)) = (v))
#define storev8(v, o, p) (*(__global waft_float8u*)((p) + 8 * (size_t)(o)) = (v))
#define storev16(v, o, p) (*(__global waft_float16u*)((p) + 16 * (size_t)(o)) = (v))
#else
#define store_t float
#define load1(p, i) ((p)[i])
#define store1(p, i, v) ((p)[i] = (v))
#define loadv2(o, p) vload2((o), (p))
#define loadv4(o, p) vload4((o), (p))
#define loadv8(o, p) vload8((o), (p))
#define loadv16(o, p) vload16((o), (p))
#define storev2(v, o, p) vstore2((v), (o), (p))
#define storev4(v, o, p) vstore4((v), (o), (p))
#define storev8(v, o, p) vstore8((v), (o), (p))
#define storev16(v, o, p) vstore16((v), (o), (p))
#endif

// WAFT_INLINE forces inlining where the compiler is Clang-based (PoCL, Oclgrind and most GPU
// drivers), plain inline elsewhere (always_inline is not among OpenCL C 1.2's attributes). It
// marks the vector helpers of the epilogues and exponentials on the GEMM, convolution, attention
// and convex paths. PoCL 3.1 had left store_epilogue16, gelu_erf16 and qkv_pack_store16 calls in
// 144, 84 and 62 of its compiled kernels (nm of its cache), each float16 passed through the
// stack. Inlining gelu_erf16 alone changed nothing (bench/RESULTS.md, three sessions): the
// epilogue around it stayed a call. With the epilogue inline too, the GELU of a 130560 x 48 x 48
// GEMM costs 1.4 ms over the products' 4.0 ms, against 2.6 ms before, and the GEMM family runs
// 2-4 % faster in the network (Zen 3, 2026-12-22).
#if defined(__clang__)
#define WAFT_INLINE __attribute__((always_inline)) inline
#else
#define WAFT_INLINE inline
#endif

// WAFT_NOINLINE marks a path that each call site takes rarely (at most once a row or pixel, for
// the last block of channels), kept out of line where inlining it at every call site cost first
// use compile time and bought nothing: store_epilogue16's tail (a vector that N cuts, a scalar
// epilogue per channel), inlined at each of a micro-kernel's stores (RM x CB in a GEMM, PX x NV
// in a direct convolution), was most of the work-group function PoCL compiles for each GEMM and
// convolution program. Out of line, that compile took 2.2-3.2x less time (GEMM 8 x 48: 2.6-2.8
// -> 0.87-0.92 s; 8 x 32: 1.5-1.7 -> 0.62-0.69 s), whole programs 1.4-1.9x less (GEMM) and
// 2.0-2.9x (direct convolutions), and a first use of DAv2S-4 at 544x960 without a table took
// 56.6-58.2 s against 73.5-74.3 s (with the QKV packing's zero padding out of line too,
// kernels/gemm.cl: 58.6-63.5 s against 87.8-88.2 s in slower minutes), the kernels as fast (Zen
// 5, bench/RESULTS.md, twenty-eighth session). A call only where the host asks for it
// (-DWAFT_OUT_OF_LINE: PoCL's CPU devices, host/program_cache.cpp device_build_options) and the
// compiler is Clang-based; elsewhere inline as before, so that no GPU program gains a call
// (some older GPU back-ends reject calls; the CPU-style kernels are in every program of their
// family). static either way: a program that never calls it has no copy of it.
#if defined(__clang__) && defined(WAFT_OUT_OF_LINE)
#define WAFT_NOINLINE static __attribute__((noinline))
#else
#define WAFT_NOINLINE static WAFT_INLINE
#endif

// prefetch_bytes(p, n): asks for the cache lines of the n bytes from p ahead of their use, where
// the host builds with -DWAFT_PREFETCH (PoCL's CPU devices, host/program_cache.hpp
// prefetch_option): Clang's __builtin_prefetch, an x86 prefetcht0 a 64-byte line. OpenCL's own
// prefetch() compiles to nothing in PoCL 3.1, and the hardware prefetchers had left the
// convex upsampling's mask reads waiting between its exponentials (Zen 5, bench/RESULTS.md,
// twenty-fifth session). A prefetch never faults, so addresses past a buffer are harmless.
// Elsewhere (GPUs, Oclgrind) it is nothing: statements only, never expressions.
// prefetch_l2_bytes(p, n): the same with locality 2 (prefetcht1: into L2 and not L1 on Intel
// cores and Zen 4 and later; earlier AMD cores fill L1 as well), for ranges whose size would
// push the data in use out of L1. prefetch_write_bytes(p, n): for lines about to be written
// (prefetchw where LLVM's target has PRFCHW, as skylake-avx512: each line comes in owned, so
// the stores into it need not wait for it to be read first; prefetcht0 on targets without).
// Each asks for every line that [p, p + n) touches, from p's line on.
#ifdef WAFT_PREFETCH
#define WAFT_PREFETCH_LINES(p, n, rw, locality)                                        \
  for (int waft_pf = -(int)((size_t)(p)&63); waft_pf < (n); waft_pf += 64)           \
  __builtin_prefetch((const __global char*)(p) + waft_pf, rw, locality)
#define prefetch_bytes(p, n) WAFT_PREFETCH_LINES(p, n, 0, 3)
#define prefetch_l2_bytes(p, n) WAFT_PREFETCH_LINES(p, n, 0, 2)
#define prefetch_write_bytes(p, n) WAFT_PREFETCH_LINES(p, n, 1, 3)
#else
#define prefetch_bytes(p, n) ((void)0)
#define prefetch_l2_bytes(p, n) ((void)0)
#define prefetch_write_bytes(p, n) ((void)0)
#endif

// Horizontal reductions of a float16 / float4 (the softmaxes, LayerNorm, the CPU attention).
inline float hsum16(float16 v) {
  const float8 a = v.lo + v.hi;
  const float4 b = a.lo + a.hi;
  const float2 c = b.lo + b.hi;
  return c.x + c.y;
}
inline float hmax16(float16 v) {
  const float8 a = fmax(v.lo, v.hi);
  const float4 b = fmax(a.lo, a.hi);
  const float2 c = fmax(b.lo, b.hi);
  return fmax(c.x, c.y);
}
inline float hsum4(float4 v) { return (v.x + v.y) + (v.z + v.w); }

// d[i] = s[i] for i < n: a contiguous run copied in float16 / float4 / scalar pieces, so that
// CPU drivers move whole vectors whatever n is (the CPU forms of the channel, window and
// token copies).
inline void copy_run(__global const store_t* s, __global store_t* d, int n) {
  int i = 0;
  for (; i + 16 <= n; i += 16) storev16(loadv16(0, s + i), 0, d + i);
  for (; i + 4 <= n; i += 4) storev4(loadv4(0, s + i), 0, d + i);
  for (; i < n; ++i) store1(d, i, load1(s, i));
}

#define ACT_NONE 0
#define ACT_GELU 1
#define ACT_SILU 2

// exp for the kernels' arithmetic (GELU, SiLU, the softmaxes: attention, bins, uncertainty and the
// convex upsampling's weights):
//   e^x = 2^n e^r,  n = x / ln 2 rounded to the nearest integer (by adding 1.5 * 2^23, after
//   which n sits in the low mantissa bits: PoCL's rint is some 15 instructions of emulation),
//   r = x - n ln 2 (ln 2 in two parts, Cody-Waite, so r is exact) in [-ln2/2, ln2/2],
//   e^r = 1 + r + r^2 P(r), P of degree 5 fitted here by weighted least squares (Lawson) to the
//   relative error of e^r, 2^n built in the exponent bits.
// Simulated in float32 against float64 on x in [-87.3, 88]: at most 0.94 ulp. Inputs below
// -87.34 (ln of the smallest normal float; -inf included, the masked scores) give exactly 0,
// inputs above 88 saturate at e^88 (SiLU's exp(-x) for x < -88 then still gives ~ -0); NaN is
// not propagated. About 17 vector instructions per 16 lanes against some 26 for PoCL's
// vectorised exp with its special cases: in the CPU attention exp was a fifth of the FMA work.
// The clamp is two comparisons and selects, not fmax/fmin: on x86 each is one vmaxps/vminps,
// where fmax's rule for a NaN operand (return the other) added a compare and a blend (PoCL);
// the results are the same, a NaN x included (it gives EXP_MIN_X's).
#define EXP_LOG2E 1.442695041f
#define EXP_LN2_HI 0.693145751953125f
#define EXP_LN2_LO 1.428606765330187e-06f
#define EXP_MIN_X -87.33654f
#define EXP_MAX_X 88.0f
#define EXP_ROUND 12582912.0f
// One body for float and float16 (T, its int type IT, as_IT/as_T reinterpret casts).
#define EXP_POLY_BODY(T, IT, as_IT, as_T)                         \
  {                                                               \
    const T xl = x > EXP_MIN_X ? x : (T)(EXP_MIN_X);               \
    const T xc = xl < EXP_MAX_X ? xl : (T)(EXP_MAX_X);             \
    const T t = fma(xc, EXP_LOG2E, EXP_ROUND);                    \
    const T n = t - EXP_ROUND;                                    \
    const T r = fma(n, -EXP_LN2_LO, fma(n, -EXP_LN2_HI, xc));     \
    T p = fma(r, 1.979035296e-04f, 1.394464867e-03f);             \
    p = fma(p, r, 8.333496749e-03f);                              \
    p = fma(p, r, 4.166629538e-02f);                              \
    p = fma(p, r, 1.666666567e-01f);                              \
    p = fma(p, r, 0.5f);                                          \
    p = fma(p, r * r, r) + 1.0f;                                  \
    /* 1.5 * 2^23's bits shift out of the 32-bit word */          \
    const T two_n = as_T((as_IT(t) + 127) << 23);                 \
    return select(p * two_n, (T)(0.0f), x < EXP_MIN_X);           \
  }
inline float exp_poly(float x) EXP_POLY_BODY(float, int, as_int, as_float)
WAFT_INLINE float16 exp16_poly(float16 x) EXP_POLY_BODY(float16, int16, as_int16, as_float16)
WAFT_INLINE float4 exp4_poly(float4 x) EXP_POLY_BODY(float4, int4, as_int4, as_float4)

// Exact (erf) GELU, as torch.nn.GELU() with approximate='none': 0.5 x (1 + erf(x / sqrt 2)),
// with erf(y) = y P(y^2) / Q(y^2) for y clamped to [-4, 4] (erfc(4) = 1.5e-8), P of degree 6 and
// Q of degree 5, fitted in float64 by iteratively reweighted least squares on y^2 times the
// error of erf (the GELU's absolute error grows with |x| times erf's; tools/fit_gelu_erf.py fits
// and checks it), relative error of the rational 2.0e-8 before float32 rounding; below x = -5.6 (GELU > -6e-8 there) the result is 0,
// where the rounding of 1 + erf would otherwise be multiplied by x. Checked in float32 (these
// fma steps, a correctly rounded division) against double, every 2e-4 on x in [-12, 12]:
// absolute error at most 8.4e-7 (x = 5.1; at most 1.9 ulp for x > 0). For negative x the error
// is absolute, as in PyTorch's own float32 x / 2 (1 + erf(x / sqrt 2)), where 1 + erf cancels:
// at most 7.9e-7, near x = -5.3, on values below 3e-7 there. End to end the official fixtures'
// errors did not move (median ratio 1.00 over 146 compared tensors, 0.34x to 2.3x).
// About 16 vector instructions and one division per lane vector. The form through erfc and the
// exp polynomial before it (no cancellation, 2.4e-7; 40 instructions and a division) made the
// GELU epilogue a fifth of the ViT MLP's first GEMM (2040 x 1536 x 384: 21-24 ms against 19-22
// without GELU, Zen 3, 2026-12-17; now 19-22), and PoCL's vectorised erf cost some 150.
// One body for float and float16 (T); the Horner steps are explicit fma, so that every driver
// rounds them alike.
#define GELU_ERF_BODY(T)                                                          \
  {                                                                               \
    const T y = clamp(x * 0.7071067811865476f, -4.0f, 4.0f);                      \
    const T s = y * y;                                                            \
    T p = fma(s, (T)(-1.332572274748145e-08f), (T)(4.72673218609998e-06f));      \
    p = fma(p, s, (T)(0.0003796770761255175f));                                   \
    p = fma(p, s, (T)(0.0037923743948340416f));                                   \
    p = fma(p, s, (T)(0.05415494740009308f));                                     \
    p = fma(p, s, (T)(0.18373578786849976f));                                     \
    p = fma(p, s, (T)(1.128379225730896f));                                       \
    T q = fma(s, (T)(6.34812968201004e-05f), (T)(0.0012957523576915264f));        \
    q = fma(q, s, (T)(0.015350403264164925f));                                    \
    q = fma(q, s, (T)(0.11338043212890625f));                                     \
    q = fma(q, s, (T)(0.49616527557373047f));                                     \
    q = fma(q, s, (T)(1.0f));                                                     \
    const T hx = 0.5f * x;                                                        \
    return select(fma(hx, y * p / q, hx), (T)(0.0f), x < -5.6f);                  \
  }
// (select takes the scalar comparison's 1 / 0, and the vector comparison's -1 / 0 lanes.)
inline float gelu_erf(float x) GELU_ERF_BODY(float)
WAFT_INLINE float16 gelu_erf16(float16 x) GELU_ERF_BODY(float16)

// 2^x by the degree-6 polynomial of Cephes' exp2f (S. Moshier): x clamped (CLAMPED, an
// expression of x), x = n + f with n = round(x) (by adding 1.5 * 2^23), |f| <= 1/2, 2^n in the
// exponent bits. At most 0.94 ulp over [-126, 0] (tools/check_softmax_exp2.py); no ln 2 range
// reduction, so about 13 vector instructions per 16 lanes against 18 for EXP_POLY_BODY.
// Callers that hold x in base 2 use it: the CPU attention's softmax (log2(e) folded into the
// queries' scale, x <= 0, clamped at -126 only) and SiLU (below, clamped to [-126, 126]).
// 2^n goes into p's exponent bits by an integer add (t's low bits hold n; 1.5 * 2^23's bits
// shift out), not a multiply: one instruction fewer on the FMA pipes, the attention's limit.
// It gives the product's bits wherever the product is normal, which is everywhere here: p lies
// in [2^(-1/2), 2^(1/2)], so the exponent field is at most 127 + 126 = 253; and p < 1 needs
// f < 0, so n > -126 under the clamp (n = -126 only for x in [-126, -125.5], where f >= 0).
#define EXP2_POLY_BODY(T, IT, as_IT, as_T, CLAMPED)                   \
  {                                                                  \
    const T xc = CLAMPED;                                            \
    const T t = xc + EXP_ROUND;                                      \
    const T f = xc - (t - EXP_ROUND);                                \
    T p = fma(f, 1.535336188319500e-4f, 1.339887440266574e-3f);      \
    p = fma(p, f, 9.618437357674640e-3f);                            \
    p = fma(p, f, 5.550332471162809e-2f);                            \
    p = fma(p, f, 2.402264791363012e-1f);                            \
    p = fma(p, f, 6.931472028550421e-1f);                            \
    p = fma(p, f, 1.0f);                                             \
    return as_T(as_IT(p) + (as_IT(t) << 23));                        \
  }
inline float exp2_poly(float x) EXP2_POLY_BODY(float, int, as_int, as_float, clamp(x, -126.0f, 126.0f))
WAFT_INLINE float16 exp2_16_poly(float16 x)
    EXP2_POLY_BODY(float16, int16, as_int16, as_float16, clamp(x, -126.0f, 126.0f))

// The softmaxes' exponentials, of max-subtracted logits (x <= 0), through base 2:
//  - exp2_nonpos16: 2^x for x <= 0, clamped at -126 only (no upper clamp, no select for
//    underflow): -inf and x < -126 give 2^-126 where exp*_poly gives 0, which a softmax's sum
//    (it holds the maximum's 1) rounds away. A NaN x stays NaN (the clamp keeps x unless it is
//    below -126: one vmaxps with x as the operand x86 returns for a NaN), so a NaN or an
//    infinite logit (inf - inf) makes its softmax NaN, as in PyTorch, rather than a plausible
//    average. The attention (its scores already in base 2) and the CPU softmax kernels take it;
//    about 13 vector instructions per 16 lanes against 18.
//  - exp16_nonpos / exp4_nonpos: e^x for x <= 0 as 2^(x log2 e). The product rounds once
//    after the subtraction (exp*_poly's reduction is exact): e^x off by up to |x| 2^-24
//    relatively, 6e-8 near the maximum where the weights count, 2e-6 at x = -30 (e^-30 = 1e-13).
//    Zen 3, `waft-bench-ops memory 272 480 48`, 3 alternating rounds against exp16_poly:
//    soft_argmax_cpu 2.72 -> 2.20 ms, convex_upsample_cpu (1 channel) 3.13 -> 2.66 ms.
#define EXP2_NONPOS_CLAMP(T) (x < -126.0f ? (T)(-126.0f) : x)
WAFT_INLINE float16 exp2_nonpos16(float16 x)
    EXP2_POLY_BODY(float16, int16, as_int16, as_float16, EXP2_NONPOS_CLAMP(float16))
WAFT_INLINE float4 exp2_nonpos4(float4 x)
    EXP2_POLY_BODY(float4, int4, as_int4, as_float4, EXP2_NONPOS_CLAMP(float4))
WAFT_INLINE float16 exp16_nonpos(float16 x) { return exp2_nonpos16(x * EXP_LOG2E); }
WAFT_INLINE float4 exp4_nonpos(float4 x) { return exp2_nonpos4(x * EXP_LOG2E); }

// SiLU x / (1 + e^-x) with e^-x = 2^(-x log2(e)): 4 fewer FMA-pipe instructions per vector than
// through exp_poly, the cost of the InstanceNorm + SiLU apply (an FMA-bound kernel: 1.20 ms
// against 0.63 ms without the SiLU for a 136x240x48 map on a Zen 3). The product x log2(e)
// rounds once (exp_poly's range reduction is exact), so e^-x is off by up to |x| log2(e) 2^-25
// ln 2 relatively, and for negative x that reaches the result almost whole: about 1.6 ulp near
// x = -3, 5 ulp at x = -10, 16 ulp (1.0e-6 relative) near x = -17, where SiLU is -5e-7; within
// 1.02e-6 relative for |x| <= 20 (tools/check_silu_exp2.py). Beyond the clamp at
// |x| log2(e) = 126 (|x| = 87.3) the result is x (x > 0) or x 2^-126 (x < 0), as the float32
// formula's x and -0.
inline float silu(float x) { return x / (1.0f + exp2_poly(x * -EXP_LOG2E)); }
WAFT_INLINE float16 silu16(float16 x) { return x / (1.0f + exp2_16_poly(x * -EXP_LOG2E)); }

inline float apply_act(float x, int act) {
  return act == ACT_GELU ? gelu_erf(x) : act == ACT_SILU ? silu(x) : x;
}
WAFT_INLINE float16 apply_act16(float16 x, int act) {
  return act == ACT_GELU ? gelu_erf16(x) : act == ACT_SILU ? silu16(x) : x;
}

// The convolution and GEMM families' epilogue: bias, activation, scale, residual.
//  - The GEMM, conv2d and Winograd families are built with -DEPI_RUNTIME and read it from their
//    kernel argument `epi` (EPI_* below; host/ops/op_util.hpp's epilogue_flags): one program
//    serves every epilogue. On PoCL a program costs 1 to 3 s to build, and the epilogue build
//    options had made 27 of the 63 programs of a first inference (DAv2S-4 at 544x960, tuning
//    included, Zen 5); the flags are tested once per 16 outputs, after the products. Only the
//    activations in the build option EPI_ACTS (a mask of 1 << ACT_*) are compiled in: each is
//    inlined at every store of the micro-kernel, and GELU and SiLU in every program made the
//    GEMM and conv2d programs take up to 2.5x as long to build.
//  - The others (conv_transpose, upconv) choose it at build time (-D): HAS_BIAS, HAS_SCALE,
//    HAS_RES (0/1) and ACT (ACT_*), and pass epi = 0.
// Absent operands are passed as any valid buffer and never read.
#ifdef EPI_RUNTIME
#define EPI_BIAS(epi) ((epi)&1)
#define EPI_SCALE(epi) (((epi) >> 1) & 1)
#define EPI_RES(epi) (((epi) >> 2) & 1)
#ifndef EPI_ACTS
#define EPI_ACTS 0
#endif
// Whether the epilogue applies activation a (ACT_*).
#define EPI_ACT_IS(a, epi) (((EPI_ACTS >> (a)) & 1) && ((epi) >> 3) == (a))
#else
#define EPI_BIAS(epi) HAS_BIAS
#define EPI_SCALE(epi) HAS_SCALE
#define EPI_RES(epi) HAS_RES
#define EPI_ACT_IS(a, epi) (ACT == (a))
#endif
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

// Finishes output channel c of output row `pix` (a flat pixel index): the scalar form of
// store_epilogue16 below, for its tail and for the GPU-style (tiled) kernels, whose work-items
// own single values.
inline void store_epilogue1(float v, int c, size_t pix, __global const store_t* bias,
                            __global const float* scale, __global const store_t* R, int r_off,
                            int ldr, __global store_t* Y, int y_off, int ldy, int epi) {
  if (EPI_BIAS(epi)) v += load1(bias, c);
  if (EPI_ACT_IS(ACT_GELU, epi)) v = gelu_erf(v);
  if (EPI_ACT_IS(ACT_SILU, epi)) v = silu(v);
  if (EPI_SCALE(epi)) v *= scale[c];
  if (EPI_RES(epi)) v += load1(R, r_off + pix * ldr + c);
  store1(Y, y_off + pix * ldy + c, v);
}

// store_epilogue16's tail: channels [c, N) of a vector that N cuts, out of line (WAFT_NOINLINE).
WAFT_NOINLINE void store_epilogue_tail16(float16 v, int c, size_t pix, int N,
                                         __global const store_t* bias, __global const float* scale,
                                         __global const store_t* R, int r_off, int ldr,
                                         __global store_t* Y, int y_off, int ldy, int epi) {
  float t[16];
  vstore16(v, 0, t);
  for (int j = 0; j < N - c; ++j)
    store_epilogue1(t[j], c + j, pix, bias, scale, R, r_off, ldr, Y, y_off, ldy, epi);
}

// Finishes 16 output channels [c, c+16) of output row `pix` (a flat pixel index) for the
// convolution and GEMM families: y = act(v + bias) * scale + residual, at channel offsets y_off
// / r_off in rows of ldy / ldr values. scale (the GEMM's layer-scale factors, float whatever the
// storage) is read only with EPI_SCALE(epi): the convolutions pass 0. The vector path when all 16
// are inside N, a scalar tail otherwise; nothing at or past N is touched.
WAFT_INLINE void store_epilogue16(float16 v, int c, size_t pix, int N,
                                  __global const store_t* bias, __global const float* scale,
                                  __global const store_t* R, int r_off, int ldr,
                                  __global store_t* Y, int y_off, int ldy, int epi) {
  if (c >= N) return;
  if (c + 16 <= N) {
    __global store_t* y = Y + y_off + pix * ldy + c;
    if (EPI_BIAS(epi)) v += loadv16(0, bias + c);
    if (EPI_ACT_IS(ACT_GELU, epi)) v = gelu_erf16(v);
    if (EPI_ACT_IS(ACT_SILU, epi)) v = silu16(v);
    if (EPI_SCALE(epi)) v *= vload16(0, scale + c);
    if (EPI_RES(epi)) v += loadv16(0, R + r_off + pix * ldr + c);
    storev16(v, 0, y);
  } else {
    store_epilogue_tail16(v, c, pix, N, bias, scale, R, r_off, ldr, Y, y_off, ldy, epi);
  }
}

// The CPU micro-kernel of the convolution families (conv2d.cl, conv_transpose.cl): per work-item
// PX pixels x NV float16 vectors of output channels, in named accumulators a<v>_<pixel>.
// DECL(i) declares pixel i's accumulators, LOADW loads the NV weight vectors at wp, STEP(i)
// multiplies pixel i's input p<i>[r] into them (STEPV(i, x): the value x, already loaded), and
// STORE_ACCS(i) passes each accumulator with its channel offset to the family's
// STORE_VEC(acc, offset).
#ifdef NV
#if NV == 1
#define DECL(i) float16 a0_##i = (float16)(0.0f);
#define LOADW const float16 w0 = loadv16(0, wp);
#define STEPV(i, x)                 \
  {                                 \
    const float16 v = (float16)(x); \
    a0_##i = fma(v, w0, a0_##i);    \
  }
#define STEP(i) STEPV(i, load1(p##i, r))
#define STORE_ACCS(i) STORE_VEC(a0_##i, 0)
#elif NV == 2
#define DECL(i) float16 a0_##i = (float16)(0.0f), a1_##i = a0_##i;
#define LOADW                        \
  const float16 w0 = loadv16(0, wp); \
  const float16 w1 = loadv16(0, wp + 16);
#define STEPV(i, x)                 \
  {                                 \
    const float16 v = (float16)(x); \
    a0_##i = fma(v, w0, a0_##i);    \
    a1_##i = fma(v, w1, a1_##i);    \
  }
#define STEP(i) STEPV(i, load1(p##i, r))
#define STORE_ACCS(i) STORE_VEC(a0_##i, 0) STORE_VEC(a1_##i, 16)
#elif NV == 3
#define DECL(i) float16 a0_##i = (float16)(0.0f), a1_##i = a0_##i, a2_##i = a0_##i;
#define LOADW                             \
  const float16 w0 = loadv16(0, wp);      \
  const float16 w1 = loadv16(0, wp + 16); \
  const float16 w2 = loadv16(0, wp + 32);
#define STEPV(i, x)                 \
  {                                 \
    const float16 v = (float16)(x); \
    a0_##i = fma(v, w0, a0_##i);    \
    a1_##i = fma(v, w1, a1_##i);    \
    a2_##i = fma(v, w2, a2_##i);    \
  }
#define STEP(i) STEPV(i, load1(p##i, r))
#define STORE_ACCS(i) STORE_VEC(a0_##i, 0) STORE_VEC(a1_##i, 16) STORE_VEC(a2_##i, 32)
#else
#error "NV must be 1, 2 or 3"
#endif
#endif

// FOR_PX(M) expands M(i) for the PX pixels of a work-item of those kernels (2, 3, 4, 6 or 8: the
// candidates of ops::conv_cpu_pixels_choice). PX comes from the launchers' options, as NV does.
#ifdef PX
#if PX == 2
#define FOR_PX(M) M(0) M(1)
#elif PX == 3
#define FOR_PX(M) M(0) M(1) M(2)
#elif PX == 4
#define FOR_PX(M) M(0) M(1) M(2) M(3)
#elif PX == 6
#define FOR_PX(M) M(0) M(1) M(2) M(3) M(4) M(5)
#elif PX == 8
#define FOR_PX(M) M(0) M(1) M(2) M(3) M(4) M(5) M(6) M(7)
#else
#error "PX must be 2, 3, 4, 6 or 8"
#endif
#endif
