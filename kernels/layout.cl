// Layout moves of the token sequences: strided copies (dropping the class token, laying the
// left and right tokens side by side on channels) and the assembly of the ViT input.

// dst[dst_off + n*dst_sn + t*dst_st + c] = src[src_off + n*src_sn + t*src_st + c]
// for n < N, t < T, c < C. Work-items: (c, t, n).
__kernel void copy3d(__global const float* src, int src_off, int src_sn, int src_st,
                     __global float* dst, int dst_off, int dst_sn, int dst_st, int N, int T,
                     int C) {
  const int c = get_global_id(0), t = get_global_id(1), n = get_global_id(2);
  if (c >= C || t >= T || n >= N) return;
  dst[dst_off + n * dst_sn + t * dst_st + c] = src[src_off + n * src_sn + t * src_st + c];
}

// out[n, t, c] = (t == 0 ? cls[c] : patch[n, t - 1, c]) + pos[t, c] for the T = 1 + h*w tokens
// of the DINOv2 input: class token first, then the patches in row-major order.
__kernel void assemble_tokens(__global const float* cls, __global const float* patch,
                              __global const float* pos, __global float* out, int N, int T, int C) {
  const int c = get_global_id(0), t = get_global_id(1), n = get_global_id(2);
  if (c >= C || t >= T || n >= N) return;
  const float v = t == 0 ? cls[c] : patch[((size_t)n * (T - 1) + (t - 1)) * C + c];
  out[((size_t)n * T + t) * C + c] = v + pos[(size_t)t * C + c];
}
