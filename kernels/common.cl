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
