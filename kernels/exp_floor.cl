// The arithmetic floor of the softmax-style kernels, for waft-bench-ops memory only (nothing in
// the network uses it): exponentials (exp16_nonpos, kernels/common.cl, as the convex upsampling
// and the soft-argmax take them, of values <= 0) or SiLUs (silu16, as the InstanceNorm + SiLU
// apply) of values loaded from a 4 KiB block that stays in the first-level cache, summed: the
// same load, subtraction and sum per vector as in those kernels, and nothing else. Each work-item does
// iters x 64 float16 of them; the shift by i 1e-6 makes each pass's values new, so that no
// compiler evaluates the exponentials once for all passes. A separate family from
// kernels/peak.cl, whose source is part of the peak cache's key.
#ifndef FLOOR_FN
#define FLOOR_FN exp16_nonpos
#endif
__kernel void exp_floor(int iters, __global const float* src, __global float* out) {
  float16 s0 = (float16)(0.0f), s1 = s0;
  for (int i = 0; i < iters; ++i) {
    const float shift = (float)i * 1e-6f;
    for (int j = 0; j < 64; j += 2) {
      s0 += FLOOR_FN(vload16(j, src) - shift);
      s1 += FLOOR_FN(vload16(j + 1, src) - shift);
    }
  }
  vstore16(s0 + s1, get_global_id(0), out);
}
