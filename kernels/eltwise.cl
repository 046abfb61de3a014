// Element-wise operations over whole tensors (memory-bound: one pass each). The network fuses
// most of these into the producers' epilogues; these are the stand-alone forms.

// y = act(x * scale + shift), act in {ACT_NONE, ACT_GELU, ACT_SILU}.
__kernel void unary(__global const store_t* x, __global store_t* y, int n, int act, float scale,
                    float shift) {
  const int i = get_global_id(0);
  if (i < n) store1(y, i, apply_act(load1(x, i) * scale + shift, act));
}

// y = a + b, element-wise over n values.
__kernel void add(__global const store_t* a, __global const store_t* b, __global store_t* y,
                  int n) {
  const int i = get_global_id(0);
  if (i < n) store1(y, i, load1(a, i) + load1(b, i));
}
