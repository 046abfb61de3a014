// Input preparation and output cropping over channels-last tensors.
//  - normalize_pad: RGB values 0..255 [N, H, W, 3] -> (x/255 - mean)/std written at (top, left)
//    of a [Nout, Hp, Wp, 3] tensor, every other pixel set to 0 (0 in normalised space, as the
//    official padding after normalisation; written here because graph buffers are reused).
//    Image n goes to batch item n * b_stride + b_off (left and right images interleaved into
//    one encoder batch without a copy). Same rounding as PyTorch: a division by 255, then a
//    difference and a division by std.
//    normalize_pad_cpu: the same for CPU drivers, a work-item per run of 16 output pixels of
//    a row (below).
//  - window_*: out[n, oy, ox, c] = in[n, oy + dy, ox + dx, c] where that lies inside the input,
//    else 0: a crop (dy, dx = top, left >= 0) or a zero-pad (dy, dx = -top, -left), or both.
//    window_cpu: a work-item per run of 16 output pixels of a row (below); window_gpu: a
//    work-item per element, channel fastest.

#define NORM_MEAN0 0.485f
#define NORM_MEAN1 0.456f
#define NORM_MEAN2 0.406f
#define NORM_SD0 0.229f
#define NORM_SD1 0.224f
#define NORM_SD2 0.225f

// One output pixel d: the input pixel s normalised, or zeros (s == 0: padding).
inline void normalize_pixel(__global const store_t* s, __global store_t* d) {
  if (!s) {
    store1(d, 0, 0.f);
    store1(d, 1, 0.f);
    store1(d, 2, 0.f);
    return;
  }
  store1(d, 0, (load1(s, 0) / 255.f - NORM_MEAN0) / NORM_SD0);
  store1(d, 1, (load1(s, 1) / 255.f - NORM_MEAN1) / NORM_SD1);
  store1(d, 2, (load1(s, 2) / 255.f - NORM_MEAN2) / NORM_SD2);
}

#define NORMALIZE_PAD_ARGS                                                                 \
  __global const store_t *rgb, int N, int H, int W, __global store_t *y, int Hp, int Wp, int top, \
      int left, int b_off, int b_stride

__kernel void normalize_pad(NORMALIZE_PAD_ARGS) {
  const int p = get_global_id(0);
  if (p >= N * Hp * Wp) return;
  const int ox = p % Wp, t = p / Wp, oy = t % Hp, n = t / Hp;
  const int iy = oy - top, ix = ox - left;
  __global store_t* d = y + (((size_t)(n * b_stride + b_off) * Hp + oy) * Wp + ox) * 3;
  const bool inside = iy >= 0 && iy < H && ix >= 0 && ix < W;
  normalize_pixel(inside ? rgb + (((size_t)n * H + iy) * W + ix) * 3 : 0, d);
}

// normalize_pad_cpu: a work-item per run of NORM_RUN output pixels of one row, (run, oy, n). A
// run inside the image is 48 contiguous values on both sides: three float16 whose lanes cycle
// through the channels, starting at channel 0, 1 and 2 (16 = 1 mod 3), normalised against
// constant vectors in the same order of operations (a division by 255, a difference, a
// division). Runs that meet the padding go pixel by pixel. A work-item per pixel spent its time
// in the flat index's divisions and scalar code: 5.7 GB/s, 17 % of the copy bandwidth, for
// 544x960 on a Zen 3.
#define NORM_RUN 16
#define NORM_CYCLE(a, b, c) (float16)(a, b, c, a, b, c, a, b, c, a, b, c, a, b, c, a)
__kernel void normalize_pad_cpu(NORMALIZE_PAD_ARGS) {
  const int ox0 = get_global_id(0) * NORM_RUN, oy = get_global_id(1), n = get_global_id(2);
  if (ox0 >= Wp || oy >= Hp || n >= N) return;
  const int iy = oy - top, ix0 = ox0 - left;
  __global store_t* d = y + (((size_t)(n * b_stride + b_off) * Hp + oy) * Wp + ox0) * 3;
  const bool row_inside = iy >= 0 && iy < H;
  __global const store_t* s = rgb + ((size_t)n * H + (row_inside ? iy : 0)) * W * 3;
  if (row_inside && ox0 + NORM_RUN <= Wp && ix0 >= 0 && ix0 + NORM_RUN <= W) {
    s += ix0 * 3;
    storev16((loadv16(0, s) / 255.f - NORM_CYCLE(NORM_MEAN0, NORM_MEAN1, NORM_MEAN2)) /
                 NORM_CYCLE(NORM_SD0, NORM_SD1, NORM_SD2),
             0, d);
    storev16((loadv16(0, s + 16) / 255.f - NORM_CYCLE(NORM_MEAN1, NORM_MEAN2, NORM_MEAN0)) /
                 NORM_CYCLE(NORM_SD1, NORM_SD2, NORM_SD0),
             0, d + 16);
    storev16((loadv16(0, s + 32) / 255.f - NORM_CYCLE(NORM_MEAN2, NORM_MEAN0, NORM_MEAN1)) /
                 NORM_CYCLE(NORM_SD2, NORM_SD0, NORM_SD1),
             0, d + 32);
    return;
  }
  const int cnt = min(NORM_RUN, Wp - ox0);
  for (int i = 0; i < cnt; ++i) {
    const int ix = ix0 + i;
    normalize_pixel(row_inside && ix >= 0 && ix < W ? s + ix * 3 : 0, d + i * 3);
  }
}
#undef NORM_CYCLE

#define WINDOW_ARGS                                                                           \
  __global const store_t *x, int H, int W, int C, __global store_t *y, int N, int Ho, int Wo, \
      int dy, int dx

// window_cpu: a work-item per run of WINDOW_RUN output pixels of one row, (run, oy, n). The
// run's pixels [a, b) read the input, the others are zeros; the input part is one contiguous
// span of (b - a) * C values, copied in float16 / float4 / scalar pieces whatever C is (a
// work-item per pixel spent its time in the index divisions: a 1-channel crop of 272x480 ran
// at 2.9 GB/s on a Zen 3, waft-bench-ops memory).
#define WINDOW_RUN 16

inline void window_zero(__global store_t* d, int n) {
  int i = 0;
#ifndef WAFT_HALF  // half: constants are stored with store1 (kernels/common.cl says why)
  for (; i + 16 <= n; i += 16) vstore16((float16)0.f, 0, d + i);
  for (; i + 4 <= n; i += 4) vstore4((float4)0.f, 0, d + i);
#endif
  for (; i < n; ++i) store1(d, i, 0.f);
}

__kernel void window_cpu(WINDOW_ARGS) {
  const int ox0 = get_global_id(0) * WINDOW_RUN, oy = get_global_id(1), n = get_global_id(2);
  if (ox0 >= Wo || oy >= Ho || n >= N) return;
  const int cnt = min(WINDOW_RUN, Wo - ox0);
  const int iy = oy + dy, ix0 = ox0 + dx;
  const bool row_inside = iy >= 0 && iy < H;
  const int a = row_inside ? clamp(-ix0, 0, cnt) : cnt;     // first pixel with ix >= 0
  const int b = row_inside ? clamp(W - ix0, a, cnt) : cnt;  // first pixel with ix >= W
  __global store_t* d = y + (((size_t)n * Ho + oy) * Wo + ox0) * C;
  window_zero(d, a * C);
  if (b > a) {
    copy_run(x + (((size_t)n * H + iy) * W + ix0 + a) * C, d + a * C, (b - a) * C);
  }
  window_zero(d + b * C, (cnt - b) * C);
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
