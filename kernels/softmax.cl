// Softmax over a channel range of each pixel of a channels-last tensor, max-subtracted (logits
// of +-100 would overflow or underflow exp otherwise), and its reductions:
//  - softmax_range: y[p, y_off + j] = softmax(x[p, x_off .. x_off + n))[j], j < n;
//  - softmax_pick:  y[p, y_off] = softmax(x[p, x_off .. x_off + n))[pick] (the uncertainty
//    output: softmax over info[0:2], channel 0);
//  - soft_argmax:   y[p, y_off] = sum_j softmax(...)[j] * j * step (the classification step's
//    disparity, step = (MAX_DISP/2)/(bins-1)).
// One work-item per pixel (the *_cpu variants below: 16 pixels); the range is walked in float16
// and float4 chunks with a scalar tail (41 bins = 2 x 16 + 2 x 4 + 1), so that exp runs
// vectorised on CPU drivers (PoCL's scalar exp in a per-work-item loop cost ~7 ns each); exp is
// exp*_poly (kernels/common.cl), without the special cases of PoCL's, and in the *_cpu variants
// exp16_nonpos (base 2, for the max-subtracted logits). The same kernels serve GPUs: the ranges
// are short and each pixel's values share cache lines.

inline float range_max(__global const store_t* x, int n) {
  float16 m16 = (float16)(-INFINITY);
  float4 m4 = (float4)(-INFINITY);
  float m = -INFINITY;
  int j = 0;
  for (; j + 16 <= n; j += 16) m16 = fmax(m16, loadv16(0, x + j));
  for (; j + 4 <= n; j += 4) m4 = fmax(m4, loadv4(0, x + j));
  for (; j < n; ++j) m = fmax(m, load1(x, j));
  return fmax(fmax(hmax16(m16), fmax(fmax(m4.x, m4.y), fmax(m4.z, m4.w))), m);
}

// sum_j exp(x[j] - m), and *t = sum_j exp(x[j] - m) * j when WEIGHTED. Vector accumulators,
// reduced once at the end.
#define RANGE_SUM_EXP(NAME, WEIGHTED)                                                              \
  inline float NAME(__global const store_t* x, int n, float m, float* t) {                         \
    const float16 iota16 = (float16)(0.f, 1.f, 2.f, 3.f, 4.f, 5.f, 6.f, 7.f, 8.f, 9.f, 10.f, 11.f, \
                                     12.f, 13.f, 14.f, 15.f);                                      \
    const float4 iota4 = (float4)(0.f, 1.f, 2.f, 3.f);                                             \
    float16 s16 = (float16)0.f, t16 = (float16)0.f;                                                \
    float4 s4 = (float4)0.f, t4 = (float4)0.f;                                                     \
    float s = 0.f, tw = 0.f;                                                                       \
    int j = 0;                                                                                     \
    for (; j + 16 <= n; j += 16) {                                                                 \
      const float16 e = exp16_poly(loadv16(0, x + j) - m);                                         \
      s16 += e;                                                                                    \
      if (WEIGHTED) t16 += e * (iota16 + (float)j);                                                \
    }                                                                                              \
    for (; j + 4 <= n; j += 4) {                                                                   \
      const float4 e = exp4_poly(loadv4(0, x + j) - m);                                            \
      s4 += e;                                                                                     \
      if (WEIGHTED) t4 += e * (iota4 + (float)j);                                                  \
    }                                                                                              \
    for (; j < n; ++j) {                                                                           \
      const float e = exp_poly(load1(x, j) - m);                                                   \
      s += e;                                                                                      \
      if (WEIGHTED) tw += e * (float)j;                                                            \
    }                                                                                              \
    *t = WEIGHTED ? hsum16(t16) + hsum4(t4) + tw : 0.f;                                            \
    return hsum16(s16) + hsum4(s4) + s;                                                            \
  }
RANGE_SUM_EXP(range_sum_exp, 0)
RANGE_SUM_EXP(range_sum_exp_weighted, 1)

// One pixel's softmax_pick and soft_argmax results (the per-pixel kernels, and the *_cpu
// kernels' last, partial block).
inline float pick_pixel(__global const store_t* xp, int n, int pick) {
  const float m = range_max(xp, n);
  float unused;
  const float s = range_sum_exp(xp, n, m, &unused);
  return exp_poly(load1(xp, pick) - m) / s;
}
inline float soft_argmax_pixel(__global const store_t* xp, int n, float step) {
  const float m = range_max(xp, n);
  float t;
  const float s = range_sum_exp_weighted(xp, n, m, &t);
  return t / s * step;
}

__kernel void softmax_range(__global const store_t* x, int x_off, int x_ld, int n,
                            __global store_t* y, int y_off, int y_ld, int pixels) {
  const int p = get_global_id(0);
  if (p >= pixels) return;
  __global const store_t* xp = x + (size_t)p * x_ld + x_off;
  __global store_t* yp = y + (size_t)p * y_ld + y_off;
  const float m = range_max(xp, n);
  float unused;
  const float inv = 1.f / range_sum_exp(xp, n, m, &unused);
  int j = 0;
  for (; j + 16 <= n; j += 16) storev16(exp16_poly(loadv16(0, xp + j) - m) * inv, 0, yp + j);
  for (; j + 4 <= n; j += 4) storev4(exp4_poly(loadv4(0, xp + j) - m) * inv, 0, yp + j);
  for (; j < n; ++j) store1(yp, j, exp_poly(load1(xp, j) - m) * inv);
}

__kernel void softmax_pick(__global const store_t* x, int x_off, int x_ld, int n, int pick,
                           __global store_t* y, int y_off, int y_ld, int pixels) {
  const int p = get_global_id(0);
  if (p >= pixels) return;
  store1(y, (size_t)p * y_ld + y_off, pick_pixel(x + (size_t)p * x_ld + x_off, n, pick));
}

// softmax_pick_cpu: the same contract as softmax_pick for CPU drivers, 16 pixels a work-item
// vectorised across the pixels (channel j of the 16 pixels in one float16: transposed float4
// loads for ranges of up to 4 channels in pixels of 4 or more, else gathered), for the short
// ranges it serves (the uncertainty: 2 channels). Per pixel, a 2-channel range was all
// scalar tails and reductions of empty vectors: 1.1 GB/s on a Zen 3 (waft-bench-ops memory).
// The last, partial block takes softmax_pick's per-pixel path.
#define PICK_PIXELS 16
inline float16 gather16(__global const store_t* x, size_t ld) {
  return (float16)(load1(x, 0), load1(x, ld), load1(x, 2 * ld), load1(x, 3 * ld), load1(x, 4 * ld),
                   load1(x, 5 * ld), load1(x, 6 * ld), load1(x, 7 * ld), load1(x, 8 * ld),
                   load1(x, 9 * ld), load1(x, 10 * ld), load1(x, 11 * ld), load1(x, 12 * ld),
                   load1(x, 13 * ld), load1(x, 14 * ld), load1(x, 15 * ld));
}

// The *_cpu kernels' head: the work-item's PICK_PIXELS pixels start at p0 (xp: their first
// logit); the last, partial block goes pixel by pixel through PER_PIXEL (an expression of xp)
// and returns.
#define PIXEL_BLOCK_HEAD(PER_PIXEL)                                        \
  const int p0 = get_global_id(0) * PICK_PIXELS;                          \
  if (p0 >= pixels) return;                                               \
  __global const store_t* xp = x + (size_t)p0 * x_ld + x_off;             \
  if (p0 + PICK_PIXELS > pixels) {                                        \
    for (int p = p0; p < pixels; ++p, xp += x_ld)                         \
      store1(y, (size_t)p * y_ld + y_off, PER_PIXEL);                     \
    return;                                                               \
  }

// The 16 pixels' results, one float each, ld apart (one vector store when they are adjacent: a
// single-channel output, the network's disparity and uncertainty).
inline void scatter16(float16 r, __global store_t* yp, int ld) {
  if (ld == 1) {
    storev16(r, 0, yp);
    return;
  }
  store1(yp, 0, r.s0);
  store1(yp, ld, r.s1);
  store1(yp, 2 * ld, r.s2);
  store1(yp, 3 * ld, r.s3);
  store1(yp, 4 * ld, r.s4);
  store1(yp, 5 * ld, r.s5);
  store1(yp, 6 * ld, r.s6);
  store1(yp, 7 * ld, r.s7);
  store1(yp, 8 * ld, r.s8);
  store1(yp, 9 * ld, r.s9);
  store1(yp, 10 * ld, r.sa);
  store1(yp, 11 * ld, r.sb);
  store1(yp, 12 * ld, r.sc);
  store1(yp, 13 * ld, r.sd);
  store1(yp, 14 * ld, r.se);
  store1(yp, 15 * ld, r.sf);
}

// Channels c .. c + 3 of the 16 pixels of a block (xp: the first pixel's channel c, ld apart),
// transposed: *t<k> holds channel c + k of the 16 pixels. One float4 load a pixel and 4 x 4
// transposes, where a float16 of one channel was 16 scalar loads, which LLVM makes a gather:
// 28 cycles for 16 lanes on the Zen 5 (a native loop of _mm512_i32gather_ps: 7.0 ns, against
// 0.9 ns for four scalar loads and inserts), most of softmax_pick_cpu's time (perf).
WAFT_INLINE void load4_transposed(__global const store_t* xp, size_t ld, float16* t0, float16* t1,
                                  float16* t2, float16* t3) {
#define LOAD_TRANSPOSED(g)                                            \
  const float4 a##g = loadv4(0, xp + (4 * g) * ld);                   \
  const float4 b##g = loadv4(0, xp + (4 * g + 1) * ld);               \
  const float4 c##g = loadv4(0, xp + (4 * g + 2) * ld);               \
  const float4 d##g = loadv4(0, xp + (4 * g + 3) * ld);               \
  const float4 abl##g = (float4)(a##g.s0, b##g.s0, a##g.s1, b##g.s1); \
  const float4 abh##g = (float4)(a##g.s2, b##g.s2, a##g.s3, b##g.s3); \
  const float4 cdl##g = (float4)(c##g.s0, d##g.s0, c##g.s1, d##g.s1); \
  const float4 cdh##g = (float4)(c##g.s2, d##g.s2, c##g.s3, d##g.s3); \
  const float4 t0##g = (float4)(abl##g.s01, cdl##g.s01);              \
  const float4 t1##g = (float4)(abl##g.s23, cdl##g.s23);              \
  const float4 t2##g = (float4)(abh##g.s01, cdh##g.s01);              \
  const float4 t3##g = (float4)(abh##g.s23, cdh##g.s23);
  LOAD_TRANSPOSED(0) LOAD_TRANSPOSED(1) LOAD_TRANSPOSED(2) LOAD_TRANSPOSED(3)
#undef LOAD_TRANSPOSED
  *t0 = (float16)(t00, t01, t02, t03);
  *t1 = (float16)(t10, t11, t12, t13);
  *t2 = (float16)(t20, t21, t22, t23);
  *t3 = (float16)(t30, t31, t32, t33);
}

#define PICK_KEPT 8
__kernel void softmax_pick_cpu(__global const store_t* x, int x_off, int x_ld, int n, int pick,
                               __global store_t* y, int y_off, int y_ld, int pixels) {
  PIXEL_BLOCK_HEAD(pick_pixel(xp, n, pick))
  __global store_t* yp = y + (size_t)p0 * y_ld + y_off;
  if (n <= 4 && x_ld >= 4) {
    // Ranges of up to four channels (the uncertainty's two): the four channels from s, the
    // range's start or, where that runs past the pixel, the pixel's last four, hold it (lanes
    // d .. d + n). Maximum, sum and pick in the order of the loops below.
    const int s = min(x_off, x_ld - 4), d = x_off - s;
    float16 t[4];
    load4_transposed(xp - d, x_ld, &t[0], &t[1], &t[2], &t[3]);
    float16 m = t[d];
    for (int k = 1; k < n; ++k) m = t[d + k] > m ? t[d + k] : m;
    float16 sum = (float16)(0.0f), picked = (float16)(0.0f);
    for (int k = 0; k < n; ++k) {
      const float16 e = exp16_nonpos(t[d + k] - m);
      sum += e;
      if (k == pick) picked = e;
    }
    scatter16(picked / sum, yp, y_ld);
    return;
  }
  // The range's values are gathered once (kept for the second pass, up to PICK_KEPT of them).
  float16 kept[PICK_KEPT];
  float16 m = (float16)(-INFINITY);
  for (int j = 0; j < n; ++j) {
    const float16 v = gather16(xp + j, x_ld);
    if (j < PICK_KEPT) kept[j] = v;
    m = v > m ? v : m;  // one vmaxps, where fmax's NaN rule adds a compare and a blend (PoCL)
  }
  float16 s = (float16)(0.0f), picked = (float16)(0.0f);
#define PICK_TERM(V)                       \
  {                                        \
    const float16 e = exp16_nonpos((V)-m); \
    s += e;                                \
    if (j == pick) picked = e;             \
  }
  int j = 0;
  for (; j < n && j < PICK_KEPT; ++j) PICK_TERM(kept[j])
  for (; j < n; ++j) PICK_TERM(gather16(xp + j, x_ld))
#undef PICK_TERM
  scatter16(picked / s, yp, y_ld);
}

__kernel void soft_argmax(__global const store_t* x, int x_off, int x_ld, int n, float step,
                          __global store_t* y, int y_off, int y_ld, int pixels) {
  const int p = get_global_id(0);
  if (p >= pixels) return;
  store1(y, (size_t)p * y_ld + y_off, soft_argmax_pixel(x + (size_t)p * x_ld + x_off, n, step));
}

// soft_argmax_cpu: soft_argmax's contract for CPU drivers, 16 pixels a work-item vectorised
// across the pixels like softmax_pick_cpu: bin j of the 16 pixels is one float16 (kept in a
// private array for the second pass, up to SOFT_ARGMAX_KEPT bins; more are gathered again), so
// that every exponential fills its lanes and no horizontal reduction remains. Per pixel, the 41
// bins were two float16, two float4 and one scalar exponential plus three horizontal sums and a
// maximum: 6 GB/s, 20 % of the copy bandwidth on a Zen 3 (waft-bench-ops memory). The bins are
// read four at a time: one float4 load per pixel, and 4 x 4 transposes (pixels 4g .. 4g + 3 by
// bins j .. j + 3) give the four bins' float16, where gathering a float16 took 16 scalar loads
// and as many inserts (Zen 3, 272x480x41, 8 alternating runs: median 2.07 ms against 2.32).
// The last, partial block takes soft_argmax's per-pixel path.
#define SOFT_ARGMAX_KEPT 64
__kernel void soft_argmax_cpu(__global const store_t* x, int x_off, int x_ld, int n, float step,
                              __global store_t* y, int y_off, int y_ld, int pixels) {
  PIXEL_BLOCK_HEAD(soft_argmax_pixel(xp, n, step))
  // The block two blocks ahead: its lines arrive while this block's exponentials are computed.
  prefetch_bytes(xp + 2 * PICK_PIXELS * x_ld, PICK_PIXELS * x_ld * (int)sizeof(store_t));
  float16 kept[SOFT_ARGMAX_KEPT];
  float16 m = (float16)(-INFINITY);
  int j = 0;
  for (; j + 4 <= n && j + 4 <= SOFT_ARGMAX_KEPT; j += 4) {
    float16 t[4];
    load4_transposed(xp + j, x_ld, &t[0], &t[1], &t[2], &t[3]);
    for (int k = 0; k < 4; ++k) {
      kept[j + k] = t[k];
      m = t[k] > m ? t[k] : m;
    }
  }
  if (j < n && n >= 4 && n <= SOFT_ARGMAX_KEPT) {
    // The last n % 4 bins: the range's last four bins, transposed, of which lanes past j are
    // new (41 bins: one), where gathering each bin cost more than the ten chunks before it.
    float16 t[4];
    load4_transposed(xp + n - 4, x_ld, &t[0], &t[1], &t[2], &t[3]);
    for (int k = j - (n - 4); k < 4; ++k) {
      kept[n - 4 + k] = t[k];
      m = t[k] > m ? t[k] : m;
    }
    j = n;
  }
  for (; j < n; ++j) {
    const float16 v = gather16(xp + j, x_ld);
    if (j < SOFT_ARGMAX_KEPT) kept[j] = v;
    m = v > m ? v : m;
  }
  // The kept bins, then any past them gathered again (two loops: a select between the two
  // sources had LLVM issue the gather for every bin).
  float16 s = (float16)(0.0f), t = (float16)(0.0f);
#define SOFT_ARGMAX_TERM(V)                 \
  {                                         \
    const float16 e = exp16_nonpos((V)-m);  \
    s += e;                                 \
    t = fma(e, (float16)((float)j), t);     \
  }
  for (j = 0; j < n && j < SOFT_ARGMAX_KEPT; ++j) SOFT_ARGMAX_TERM(kept[j])
  for (; j < n; ++j) SOFT_ARGMAX_TERM(gather16(xp + j, x_ld))
#undef SOFT_ARGMAX_TERM
  const float16 r = t / s * step;
  __global store_t* yp = y + (size_t)p0 * y_ld + y_off;
  scatter16(r, yp, y_ld);
}
