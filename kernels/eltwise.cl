// Element-wise operations over whole tensors (memory-bound: one pass each). The network fuses
// most of these into the producers' epilogues; these are the stand-alone forms.

// y = act(x * scale + shift), act in {ACT_NONE, ACT_GELU, ACT_SILU}.
__kernel void unary(__global const float* x, __global float* y, int n, int act, float scale,
                    float shift) {
  const int i = get_global_id(0);
  if (i < n) y[i] = apply_act(x[i] * scale + shift, act);
}

// y = a + b, element-wise over n values.
__kernel void add(__global const float* a, __global const float* b, __global float* y, int n) {
  const int i = get_global_id(0);
  if (i < n) y[i] = a[i] + b[i];
}
