// Helpers shared by every kernel family (prepended to each family's source by the host).
// OpenCL C 1.2 only; extensions are enabled by the families that need them, behind host checks.

#define ACT_NONE 0
#define ACT_GELU 1
#define ACT_SILU 2

// Exact (erf) GELU, as torch.nn.GELU() with approximate='none'.
inline float gelu_erf(float x) { return 0.5f * x * (1.0f + erf(x * 0.7071067811865476f)); }
inline float16 gelu_erf16(float16 x) { return 0.5f * x * (1.0f + erf(x * 0.7071067811865476f)); }

inline float silu(float x) { return x / (1.0f + exp(-x)); }
inline float16 silu16(float16 x) { return x / (1.0f + exp(-x)); }

inline float apply_act(float x, int act) {
  return act == ACT_GELU ? gelu_erf(x) : act == ACT_SILU ? silu(x) : x;
}
inline float16 apply_act16(float16 x, int act) {
  return act == ACT_GELU ? gelu_erf16(x) : act == ACT_SILU ? silu16(x) : x;
}

// The CPU micro-kernel of the convolution families (conv2d.cl, conv_transpose.cl): per work-item
// PX pixels x NV float16 vectors of output channels, in named accumulators a<v>_<pixel>.
// DECL(i) declares pixel i's accumulators, LOADW loads the NV weight vectors at wp, STEP(i)
// multiplies pixel i's input p<i>[r] into them, and STORE_ACCS(i) passes each accumulator with
// its channel offset to the family's STORE_VEC(acc, offset).
#ifdef NV
#if NV == 1
#define DECL(i) float16 a0_##i = (float16)(0.0f);
#define LOADW const float16 w0 = vload16(0, wp);
#define STEP(i)                           \
  {                                       \
    const float16 v = (float16)(p##i[r]); \
    a0_##i = fma(v, w0, a0_##i);          \
  }
#define STORE_ACCS(i) STORE_VEC(a0_##i, 0)
#elif NV == 2
#define DECL(i) float16 a0_##i = (float16)(0.0f), a1_##i = a0_##i;
#define LOADW                        \
  const float16 w0 = vload16(0, wp); \
  const float16 w1 = vload16(0, wp + 16);
#define STEP(i)                           \
  {                                       \
    const float16 v = (float16)(p##i[r]); \
    a0_##i = fma(v, w0, a0_##i);          \
    a1_##i = fma(v, w1, a1_##i);          \
  }
#define STORE_ACCS(i) STORE_VEC(a0_##i, 0) STORE_VEC(a1_##i, 16)
#elif NV == 3
#define DECL(i) float16 a0_##i = (float16)(0.0f), a1_##i = a0_##i, a2_##i = a0_##i;
#define LOADW                             \
  const float16 w0 = vload16(0, wp);      \
  const float16 w1 = vload16(0, wp + 16); \
  const float16 w2 = vload16(0, wp + 32);
#define STEP(i)                           \
  {                                       \
    const float16 v = (float16)(p##i[r]); \
    a0_##i = fma(v, w0, a0_##i);          \
    a1_##i = fma(v, w1, a1_##i);          \
    a2_##i = fma(v, w2, a2_##i);          \
  }
#define STORE_ACCS(i) STORE_VEC(a0_##i, 0) STORE_VEC(a1_##i, 16) STORE_VEC(a2_##i, 32)
#else
#error "NV must be 1, 2 or 3"
#endif
#endif
