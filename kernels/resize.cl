// Resampling of channels-last maps [N, H, W, C].
//
// Bilinear, align_corners=True (the image -> 14/16 grid resize and the DPT x2 upsample):
// src = dst * (in - 1) / (out - 1), src = 0 when out == 1, taps floor(src) and floor(src) + 1
// (the second clamped to in - 1), no antialiasing even when shrinking. The source position is
// computed exactly in integers (quotient and remainder of dst * (in - 1) by out - 1), so the
// weights carry no rounding of a float scale.
//
// Bicubic with PyTorch's semantics for a given scale factor (the DINOv2 pos-embed): src =
// ratio * (dst + 0.5) - 0.5 in float, ratio = 1/scale_factor per axis; src is not clamped; taps
// floor(src) - 1 .. floor(src) + 2 clamped to [0, in - 1]; cubic convolution with A = -0.75,
// applied along columns first and then along rows. The integer index is limited to in - 1 and the
// fraction to [0, 1] (PyTorch's guard, inactive for the pos-embed ratios).
//
// Variants: *_cpu: a work-item per output pixel (bilinear_cpu: per run of 8 pixels of a row),
// vectorised over channels (float16, float4, then scalars); *_gpu: a work-item per output
// element, channel fastest (neighbouring work-items read and write neighbouring addresses).
// Outputs are written at channel offset y_off of a tensor with y_ld channels; the bicubic kernels
// also take a pixel offset and a per-batch pixel stride on both sides (a grid stored inside a
// token sequence).

// Exact align_corners=True source position of output index d: index i0 and fraction l.
inline void src_align_corners(int d, int in, int out, int* i0, float* l) {
  if (out <= 1 || in <= 1) {
    *i0 = 0;
    *l = 0.f;
    return;
  }
  const int num = d * (in - 1);
  const int q = num / (out - 1);
  *i0 = q;
  *l = (float)(num - q * (out - 1)) / (float)(out - 1);
}

// bilinear_cpu: a work-item per run of BILINEAR_RUN output pixels of a row, (run, oy, n). The
// row's source rows and weight are computed once, and the columns' exact positions are stepped
// (quotient and remainder of ox * (Wi - 1) by Wo - 1, advanced by those of Wi - 1) without a
// division: two integer divisions a pixel made the 3-channel image resize (the encoder's first
// layer, 2 x 544x960 -> 476x840) run at 11 % of the copy bandwidth on a Zen 3.
#define BILINEAR_RUN 8
__kernel void bilinear_cpu(__global const store_t* x, int N, int Hi, int Wi, int C,
                           __global store_t* y, int Ho, int Wo, int y_off, int y_ld) {
  const int ox0 = get_global_id(0) * BILINEAR_RUN, oy = get_global_id(1), n = get_global_id(2);
  if (ox0 >= Wo || oy >= Ho || n >= N) return;
  int y0;
  float ly;
  src_align_corners(oy, Hi, Ho, &y0, &ly);
  const int y1 = min(y0 + 1, Hi - 1);
  // Column position of ox0 and the step per output column (all zero when Wo or Wi is 1, as
  // src_align_corners).
  const int den = Wo > 1 && Wi > 1 ? Wo - 1 : 1;
  const int span = Wo > 1 && Wi > 1 ? Wi - 1 : 0;
  int q = ox0 * span / den;
  int r = ox0 * span - q * den;
  const int dq = span / den, dr = span - dq * den;
  __global const store_t* base = x + (size_t)n * Hi * Wi * C;
  __global const store_t* row0 = base + (size_t)y0 * Wi * C;
  __global const store_t* row1 = base + (size_t)y1 * Wi * C;
  const int end = min(ox0 + BILINEAR_RUN, Wo);
  for (int ox = ox0; ox < end; ++ox) {
    const int x0 = q, x1 = min(q + 1, Wi - 1);
    const float lx = (float)r / (float)den;
    __global const store_t* p00 = row0 + (size_t)x0 * C;
    __global const store_t* p01 = row0 + (size_t)x1 * C;
    __global const store_t* p10 = row1 + (size_t)x0 * C;
    __global const store_t* p11 = row1 + (size_t)x1 * C;
    const float w00 = (1.f - ly) * (1.f - lx), w01 = (1.f - ly) * lx;
    const float w10 = ly * (1.f - lx), w11 = ly * lx;
    __global store_t* d = y + ((size_t)(n * Ho + oy) * Wo + ox) * y_ld + y_off;
#define BILINEAR_TAP1(c) \
  (w00 * load1(p00, c) + w01 * load1(p01, c) + w10 * load1(p10, c) + w11 * load1(p11, c))
    if (C == 3) {  // the image: straight-line code, where the channel loop's tail ran 3 times
      const float r0 = BILINEAR_TAP1(0), r1 = BILINEAR_TAP1(1), r2 = BILINEAR_TAP1(2);
      store1(d, 0, r0);
      store1(d, 1, r1);
      store1(d, 2, r2);
    } else {
      int c = 0;
      for (; c + 16 <= C; c += 16)
        storev16(w00 * loadv16(0, p00 + c) + w01 * loadv16(0, p01 + c) +
                     w10 * loadv16(0, p10 + c) + w11 * loadv16(0, p11 + c),
                 0, d + c);
      for (; c + 4 <= C; c += 4)
        storev4(w00 * loadv4(0, p00 + c) + w01 * loadv4(0, p01 + c) +
                    w10 * loadv4(0, p10 + c) + w11 * loadv4(0, p11 + c),
                0, d + c);
      for (; c < C; ++c) store1(d, c, BILINEAR_TAP1(c));
    }
#undef BILINEAR_TAP1
    q += dq;
    r += dr;
    if (r >= den) {
      r -= den;
      ++q;
    }
  }
}

__kernel void bilinear_gpu(__global const store_t* x, int N, int Hi, int Wi, int C,
                           __global store_t* y, int Ho, int Wo, int y_off, int y_ld) {
  const int e = get_global_id(0);
  if (e >= N * Ho * Wo * C) return;
  const int c = e % C, p = e / C;
  const int ox = p % Wo, t = p / Wo, oy = t % Ho, n = t / Ho;
  int y0, x0;
  float ly, lx;
  src_align_corners(oy, Hi, Ho, &y0, &ly);
  src_align_corners(ox, Wi, Wo, &x0, &lx);
  const int y1 = min(y0 + 1, Hi - 1), x1 = min(x0 + 1, Wi - 1);
  __global const store_t* base = x + (size_t)n * Hi * Wi * C + c;
  const float v00 = load1(base, ((size_t)y0 * Wi + x0) * C);
  const float v01 = load1(base, ((size_t)y0 * Wi + x1) * C);
  const float v10 = load1(base, ((size_t)y1 * Wi + x0) * C);
  const float v11 = load1(base, ((size_t)y1 * Wi + x1) * C);
  store1(y, (size_t)p * y_ld + y_off + c,
         (1.f - ly) * ((1.f - lx) * v00 + lx * v01) + ly * ((1.f - lx) * v10 + lx * v11));
}

// --- bicubic ---------------------------------------------------------------------------------

#define CUBIC_A (-0.75f)

// Keys' cubic convolution weights of the taps at offsets -1, 0, +1, +2 for fraction t.
inline float4 cubic_weights(float t) {
  const float A = CUBIC_A;
  const float x0 = t + 1.f, x1 = t, x2 = 1.f - t, x3 = 2.f - t;
  float4 w;
  w.s0 = ((A * x0 - 5.f * A) * x0 + 8.f * A) * x0 - 4.f * A;  // 1 <= |x| < 2
  w.s1 = ((A + 2.f) * x1 - (A + 3.f)) * x1 * x1 + 1.f;        // |x| < 1
  w.s2 = ((A + 2.f) * x2 - (A + 3.f)) * x2 * x2 + 1.f;
  w.s3 = ((A * x3 - 5.f * A) * x3 + 8.f * A) * x3 - 4.f * A;
  return w;
}

// First tap index (floor(src) - 1, unclamped) and the weights of output index d.
inline float4 cubic_src(int d, float ratio, int in, int* first) {
  // Rounded like PyTorch's scalar code: a product, then a difference (no fused multiply-add,
  // which would move src by up to an ulp, about 4e-6 at src ~ 34).
#pragma OPENCL FP_CONTRACT OFF
  const float s = ratio * ((float)d + 0.5f) - 0.5f;
  const float f = floor(s);
  int i = min((int)f, in - 1);
  const float t = clamp(s - (float)i, 0.f, 1.f);
  *first = i - 1;
  return cubic_weights(t);
}

// Clamped tap indices of four taps starting at `first`.
inline int4 cubic_taps(int first, int in) {
  return clamp((int4)(first, first + 1, first + 2, first + 3), (int4)0, (int4)(in - 1));
}

#define BICUBIC_ARGS                                                                             \
  __global const store_t *x, int N, int Hi, int Wi, int C, int x_pix_off, int x_pix_stride,      \
      int x_ld, __global store_t *y, int Ho, int Wo, int y_pix_off, int y_pix_stride, int y_off, \
      int y_ld, float ratio_h, float ratio_w

__kernel void bicubic_cpu(BICUBIC_ARGS) {
  const int p = get_global_id(0);
  if (p >= N * Ho * Wo) return;
  const int ox = p % Wo, t = p / Wo, oy = t % Ho, n = t / Ho;
  int fy, fx;
  const float4 wy = cubic_src(oy, ratio_h, Hi, &fy), wx = cubic_src(ox, ratio_w, Wi, &fx);
  const int4 ry = cubic_taps(fy, Hi), cx = cubic_taps(fx, Wi);
  __global const store_t* base = x + ((size_t)n * x_pix_stride + x_pix_off) * x_ld;
  __global store_t* d =
      y + ((size_t)n * y_pix_stride + y_pix_off + (size_t)oy * Wo + ox) * y_ld + y_off;
  __global const store_t* r0 = base + (size_t)ry.s0 * Wi * x_ld;
  __global const store_t* r1 = base + (size_t)ry.s1 * Wi * x_ld;
  __global const store_t* r2 = base + (size_t)ry.s2 * Wi * x_ld;
  __global const store_t* r3 = base + (size_t)ry.s3 * Wi * x_ld;
  const size_t o0 = (size_t)cx.s0 * x_ld, o1 = (size_t)cx.s1 * x_ld, o2 = (size_t)cx.s2 * x_ld,
               o3 = (size_t)cx.s3 * x_ld;
#define CUBIC_ROW(LOAD, r, c)                                                                \
  (wx.s0 * LOAD(0, r + o0 + c) + wx.s1 * LOAD(0, r + o1 + c) + wx.s2 * LOAD(0, r + o2 + c) + \
   wx.s3 * LOAD(0, r + o3 + c))
#define CUBIC_ALL(LOAD, c)                                           \
  (wy.s0 * CUBIC_ROW(LOAD, r0, c) + wy.s1 * CUBIC_ROW(LOAD, r1, c) + \
   wy.s2 * CUBIC_ROW(LOAD, r2, c) + wy.s3 * CUBIC_ROW(LOAD, r3, c))
#define LOAD1(z, ptr) load1(ptr, 0)
  int c = 0;
  for (; c + 16 <= C; c += 16) storev16(CUBIC_ALL(loadv16, c), 0, d + c);
  for (; c + 4 <= C; c += 4) storev4(CUBIC_ALL(loadv4, c), 0, d + c);
  for (; c < C; ++c) store1(d, c, CUBIC_ALL(LOAD1, c));
}

__kernel void bicubic_gpu(BICUBIC_ARGS) {
  const int e = get_global_id(0);
  if (e >= N * Ho * Wo * C) return;
  const int c = e % C, p = e / C;
  const int ox = p % Wo, t = p / Wo, oy = t % Ho, n = t / Ho;
  int fy, fx;
  const float4 wy = cubic_src(oy, ratio_h, Hi, &fy), wx = cubic_src(ox, ratio_w, Wi, &fx);
  const int4 ry = cubic_taps(fy, Hi), cx = cubic_taps(fx, Wi);
  __global const store_t* base = x + ((size_t)n * x_pix_stride + x_pix_off) * x_ld + c;
  __global const store_t* r0 = base + (size_t)ry.s0 * Wi * x_ld;
  __global const store_t* r1 = base + (size_t)ry.s1 * Wi * x_ld;
  __global const store_t* r2 = base + (size_t)ry.s2 * Wi * x_ld;
  __global const store_t* r3 = base + (size_t)ry.s3 * Wi * x_ld;
  const size_t o0 = (size_t)cx.s0 * x_ld, o1 = (size_t)cx.s1 * x_ld, o2 = (size_t)cx.s2 * x_ld,
               o3 = (size_t)cx.s3 * x_ld;
  store1(y, ((size_t)n * y_pix_stride + y_pix_off + (size_t)oy * Wo + ox) * y_ld + y_off + c,
         CUBIC_ALL(LOAD1, 0));
}
