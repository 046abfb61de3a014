// Element-wise operations over whole tensors (memory-bound: one pass each). The network fuses
// most of these into the producers' epilogues; these are the stand-alone forms, each in two
// variants of one contract:
//  - *_gpu: a work-item per value (consecutive work-items, consecutive addresses: coalesced).
//  - *_cpu: EW_VEC = 16 consecutive values per work-item, one vector load and store each, and
//    a scalar tail. PoCL did not vectorise the one-value form across work-items: an add of two
//    136x240x48 maps ran at 12.4 GB/s, a SiLU at 6.4 (Zen 3, waft-bench-ops memory).

#define EW_VEC 16

// y = act(x * scale + shift), act in {ACT_NONE, ACT_GELU, ACT_SILU}.
__kernel void unary_gpu(__global const store_t* x, __global store_t* y, int n, int act,
                        float scale, float shift) {
  const int i = get_global_id(0);
  if (i < n) store1(y, i, apply_act(load1(x, i) * scale + shift, act));
}

__kernel void unary_cpu(__global const store_t* x, __global store_t* y, int n, int act,
                        float scale, float shift) {
  const int i0 = get_global_id(0) * EW_VEC;
  if (i0 + EW_VEC <= n) {
    storev16(apply_act16(loadv16(0, x + i0) * scale + shift, act), 0, y + i0);
    return;
  }
  for (int i = i0; i < n; ++i) store1(y, i, apply_act(load1(x, i) * scale + shift, act));
}

// y = a + b, element-wise over n values.
__kernel void add_gpu(__global const store_t* a, __global const store_t* b, __global store_t* y,
                      int n) {
  const int i = get_global_id(0);
  if (i < n) store1(y, i, load1(a, i) + load1(b, i));
}

__kernel void add_cpu(__global const store_t* a, __global const store_t* b, __global store_t* y,
                      int n) {
  const int i0 = get_global_id(0) * EW_VEC;
  if (i0 + EW_VEC <= n) {
    storev16(loadv16(0, a + i0) + loadv16(0, b + i0), 0, y + i0);
    return;
  }
  for (int i = i0; i < n; ++i) store1(y, i, load1(a, i) + load1(b, i));
}
