// Layout moves of the token sequences: strided copies (dropping the class token, laying the
// left and right tokens side by side on channels) and the assembly of the ViT input.

// dst[dst_off + n*dst_sn + t*dst_st + c] = src[src_off + n*src_sn + t*src_st + c]
// for n < N, t < T, c < C, in two variants:
//  - copy3d_gpu: a work-item per element, (c, t, n), consecutive channels coalesced;
//  - copy3d_cpu: a work-item per COPY3D_TOKENS tokens of one n, each token's C channels in
//    float16 / float4 / scalar pieces. The per-element form ran at 6.3 GB/s on a Zen 3 for two
//    136x240x48 maps laid side by side (waft-bench-ops memory): PoCL did not vectorise it.
#define COPY3D_TOKENS 16

__kernel void copy3d_cpu(__global const store_t* src, int src_off, int src_sn, int src_st,
                         __global store_t* dst, int dst_off, int dst_sn, int dst_st, int N, int T,
                         int C) {
  const int t0 = get_global_id(0) * COPY3D_TOKENS, n = get_global_id(1);
  if (t0 >= T || n >= N) return;
  const int t1 = min(t0 + COPY3D_TOKENS, T);
  for (int t = t0; t < t1; ++t)
    copy_run(src + src_off + n * src_sn + t * src_st, dst + dst_off + n * dst_sn + t * dst_st, C);
}

__kernel void copy3d_gpu(__global const store_t* src, int src_off, int src_sn, int src_st,
                     __global store_t* dst, int dst_off, int dst_sn, int dst_st, int N, int T,
                     int C) {
  const int c = get_global_id(0), t = get_global_id(1), n = get_global_id(2);
  if (c >= C || t >= T || n >= N) return;
  store1(dst, dst_off + n * dst_sn + t * dst_st + c,
         load1(src, src_off + n * src_sn + t * src_st + c));
}

// out[n, t, c] = (t == 0 ? cls[c] : patch[n, t - 1, c]) + pos[t, c] for the T = 1 + h*w tokens
// of the DINOv2 input: class token first, then the patches in row-major order.
__kernel void assemble_tokens(__global const store_t* cls, __global const store_t* patch,
                              __global const store_t* pos, __global store_t* out, int N, int T,
                              int C) {
  const int c = get_global_id(0), t = get_global_id(1), n = get_global_id(2);
  if (c >= C || t >= T || n >= N) return;
  const float v = t == 0 ? load1(cls, c) : load1(patch, ((size_t)n * (T - 1) + (t - 1)) * C + c);
  store1(out, ((size_t)n * T + t) * C + c, v + load1(pos, (size_t)t * C + c));
}
