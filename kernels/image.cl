// Input preparation and output cropping over channels-last tensors.
//  - normalize_pad: RGB values 0..255 [N, H, W, 3] -> (x/255 - mean)/std written at (top, left)
//    of a [Nout, Hp, Wp, 3] tensor, every other pixel set to 0 (0 in normalised space, as the
//    official padding after normalisation; written here because graph buffers are reused).
//    Image n goes to batch item n * b_stride + b_off (left and right images interleaved into
//    one encoder batch without a copy). Same rounding as PyTorch: a division by 255, then a
//    difference and a division by std.
//  - window_*: out[n, oy, ox, c] = in[n, oy + dy, ox + dx, c] where that lies inside the input,
//    else 0: a crop (dy, dx = top, left >= 0) or a zero-pad (dy, dx = -top, -left), or both.
//    window_cpu: a work-item per output pixel, vectorised over channels; window_gpu: a
//    work-item per element, channel fastest.

__kernel void normalize_pad(__global const store_t* rgb, int N, int H, int W, __global store_t* y,
                            int Hp, int Wp, int top, int left, int b_off, int b_stride) {
  const int p = get_global_id(0);
  if (p >= N * Hp * Wp) return;
  const int ox = p % Wp, t = p / Wp, oy = t % Hp, n = t / Hp;
  const int iy = oy - top, ix = ox - left;
  __global store_t* d = y + (((size_t)(n * b_stride + b_off) * Hp + oy) * Wp + ox) * 3;
  if (iy < 0 || iy >= H || ix < 0 || ix >= W) {
    store1(d, 0, 0.f);
    store1(d, 1, 0.f);
    store1(d, 2, 0.f);
    return;
  }
  __global const store_t* s = rgb + (((size_t)n * H + iy) * W + ix) * 3;
  store1(d, 0, (load1(s, 0) / 255.f - 0.485f) / 0.229f);
  store1(d, 1, (load1(s, 1) / 255.f - 0.456f) / 0.224f);
  store1(d, 2, (load1(s, 2) / 255.f - 0.406f) / 0.225f);
}

#define WINDOW_ARGS                                                                           \
  __global const store_t *x, int H, int W, int C, __global store_t *y, int N, int Ho, int Wo, \
      int dy, int dx

__kernel void window_cpu(WINDOW_ARGS) {
  const int p = get_global_id(0);
  if (p >= N * Ho * Wo) return;
  const int ox = p % Wo, t = p / Wo, oy = t % Ho, n = t / Ho;
  const int iy = oy + dy, ix = ox + dx;
  __global store_t* d = y + (size_t)p * C;
  int c = 0;
  if (iy < 0 || iy >= H || ix < 0 || ix >= W) {
#ifndef WAFT_HALF  // half: constants are stored with store1 (kernels/common.cl says why)
    for (; c + 16 <= C; c += 16) vstore16((float16)0.f, 0, d + c);
    for (; c + 4 <= C; c += 4) vstore4((float4)0.f, 0, d + c);
#endif
    for (; c < C; ++c) store1(d, c, 0.f);
    return;
  }
  __global const store_t* s = x + (((size_t)n * H + iy) * W + ix) * C;
  for (; c + 16 <= C; c += 16) storev16(loadv16(0, s + c), 0, d + c);
  for (; c + 4 <= C; c += 4) storev4(loadv4(0, s + c), 0, d + c);
  for (; c < C; ++c) store1(d, c, load1(s, c));
}

__kernel void window_gpu(WINDOW_ARGS) {
  const int e = get_global_id(0);
  if (e >= N * Ho * Wo * C) return;
  const int c = e % C, p = e / C;
  const int ox = p % Wo, t = p / Wo, oy = t % Ho, n = t / Ho;
  const int iy = oy + dy, ix = ox + dx;
  const bool inside = iy >= 0 && iy < H && ix >= 0 && ix < W;
  store1(y, e, inside ? load1(x, (((size_t)n * H + iy) * W + ix) * C + c) : 0.f);
}
