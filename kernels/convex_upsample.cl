// Convex x2 upsampling fused with its softmax (RAFT-style, as in WAFT's convex_upsample):
//   out[n, 2y+a, 2x+b, c] = mult * sum_k softmax_k(scale * mask[n, y, x, 4k + 2a + b])
//                                  * x_pad[n, y + ky - 1, x + kx - 1, c],   k = 3 ky + kx,
// x_pad zero-padded by one pixel. The padded zeros keep their share of the softmax (the weights
// are normalised over all nine neighbours, then the missing ones contribute nothing), which is
// what pulls values at the border towards 0 in the official code.
// Inputs: x channels [x_off, x_off + C) of a tensor with x_ld channels, mask channels
// [m_off, m_off + 36) of a tensor with m_ld channels, both at H x W; output at channel offset
// y_off of a [N, 2H, 2W, y_ld] tensor.
//  - convex_upsample_cpu: a work-item per low-resolution pixel. The 36 weights are computed once
//    (max-subtracted softmaxes, the four sub-pixels' side by side in float16), then each channel
//    chunk (float16, float4) of the nine neighbours is loaded once and blended into the four
//    outputs; single channels blend the four sub-pixels at once in the weights' layout. With
//    -DPAIR=1 the same weights also blend a second input into a second output.
//  - convex_upsample_gpu: a work-item per output element, channel fastest; each recomputes its
//    sub-pixel's nine-way softmax (the mask values are shared by neighbouring work-items and hit
//    the cache).

#define CONVEX_ARGS                                                                               \
  __global const store_t *x, int x_off, int x_ld, int C, __global const store_t *mask, int m_off, \
      int m_ld, int N, int H, int W, float scale, float mult, __global store_t *y, int y_off,     \
      int y_ld

// One target of convex_upsample_cpu: channels [x_off, x_off + C) of x blended with the nine
// neighbours' normalised weights wa, wb, wc (the sub-pixels side by side, see below; 0 for
// neighbours outside the map), times mult, into channel y_off of y. WAFT_INLINE: PoCL left it a
// call, its float16 arguments passed through the stack (the 1-channel case 3.9 ms against 3.2
// inline, Zen 3).
WAFT_INLINE void convex_blend_cpu(float16 wa, float16 wb, float4 wc, float mult, int n, int yy,
                                  int xx, int H, int W, __global const store_t* x, int x_off,
                                  int x_ld, int C, __global store_t* y, int y_off, int y_ld) {
  const float4 w0 = wa.s0123, w1 = wa.s4567, w2 = wa.s89ab, w3 = wa.scdef;
  const float4 w4 = wb.s0123, w5 = wb.s4567, w6 = wb.s89ab, w7 = wb.scdef, w8 = wc;
  // Neighbours outside the map: a clamped, valid address (their weight is 0).
  const int ya = max(yy - 1, 0), yb = min(yy + 1, H - 1);
  const int xa = max(xx - 1, 0), xb = min(xx + 1, W - 1);
  __global const store_t* img = x + (size_t)n * H * W * x_ld + x_off;
#define NB(k, r, q) __global const store_t* nb##k = img + ((size_t)(r)*W + (q)) * x_ld;
  NB(0, ya, xa)
  NB(1, ya, xx)
  NB(2, ya, xb) NB(3, yy, xa) NB(4, yy, xx) NB(5, yy, xb) NB(6, yb, xa) NB(7, yb, xx) NB(8, yb, xb)
#undef NB

      const size_t row = (size_t)2 * W * y_ld;  // one output row
  __global store_t* d0 = y + (((size_t)n * 2 * H + 2 * yy) * 2 * W + 2 * xx) * y_ld + y_off;
  __global store_t* d1 = d0 + y_ld;
  __global store_t* d2 = d0 + row;
  __global store_t* d3 = d2 + y_ld;

#define TAP(k, VT, LOAD)             \
  {                                  \
    const VT v = LOAD(0, nb##k + c); \
    o0 += w##k.s0 * v;               \
    o1 += w##k.s1 * v;               \
    o2 += w##k.s2 * v;               \
    o3 += w##k.s3 * v;               \
  }
#define CONVEX_BLEND(VT, LOAD, STORE)                                                    \
  {                                                                                      \
    VT o0 = (VT)0.f, o1 = (VT)0.f, o2 = (VT)0.f, o3 = (VT)0.f;                           \
    TAP(0, VT, LOAD)                                                                     \
    TAP(1, VT, LOAD)                                                                     \
    TAP(2, VT, LOAD) TAP(3, VT, LOAD) TAP(4, VT, LOAD) TAP(5, VT, LOAD) TAP(6, VT, LOAD) \
        TAP(7, VT, LOAD) TAP(8, VT, LOAD) STORE(o0 * mult, 0, d0 + c);                   \
    STORE(o1 * mult, 0, d1 + c);                                                         \
    STORE(o2 * mult, 0, d2 + c);                                                         \
    STORE(o3 * mult, 0, d3 + c);                                                         \
  }
  int c = 0;
  for (; c + 16 <= C; c += 16) CONVEX_BLEND(float16, loadv16, storev16)
#undef CONVEX_BLEND
#undef TAP
  // Chunks of 4 channels (the iterations' info): the four sub-pixels' outputs as one float16,
  // lane 4 s + c, from one product a neighbour: its four weights, each repeated over 4 lanes,
  // times its 4 values repeated 4 times. Per sub-pixel (four float4 sums) the weights' lanes
  // were 36 broadcasts for 36 float4 products.
#define REP4(w) (float16)((float4)((w).s0), (float4)((w).s1), (float4)((w).s2), (float4)((w).s3))
#define VAL4(k) (float16)(v##k, v##k, v##k, v##k)
  for (; c + 4 <= C; c += 4) {
#define LD4(k) const float4 v##k = loadv4(0, nb##k + c);
    LD4(0) LD4(1) LD4(2) LD4(3) LD4(4) LD4(5) LD4(6) LD4(7) LD4(8)
#undef LD4
    float16 o = REP4(w0) * VAL4(0);
#define TAP4(k) o = fma(REP4(w##k), VAL4(k), o);
    TAP4(1) TAP4(2) TAP4(3) TAP4(4) TAP4(5) TAP4(6) TAP4(7) TAP4(8)
#undef TAP4
    o *= mult;
    storev4(o.s0123, 0, d0 + c);
    storev4(o.s4567, 0, d1 + c);
    storev4(o.s89ab, 0, d2 + c);
    storev4(o.scdef, 0, d3 + c);
  }
#undef REP4
#undef VAL4
  // Single channels (the disparity, C = 1, and the tails): the four sub-pixels at once, each
  // neighbour's float4 of weights times its value (a broadcast load), in two chains of FMAs.
  // Blending each sub-pixel alone took 36 lane extractions and 36 scalar products; two float16
  // products over the neighbours' values repeated 4 times, then a fold, ran as fast as this
  // (Zen 3, `waft-bench-ops memory 272 480 48 --kernels-b`: within 1 %), in more instructions.
  for (; c < C; ++c) {
    float4 o = w0 * load1(nb0, c), o2 = w1 * load1(nb1, c);
    o = fma(w2, (float4)(load1(nb2, c)), o);
    o2 = fma(w3, (float4)(load1(nb3, c)), o2);
    o = fma(w4, (float4)(load1(nb4, c)), o);
    o2 = fma(w5, (float4)(load1(nb5, c)), o2);
    o = fma(w6, (float4)(load1(nb6, c)), o);
    o2 = fma(w7, (float4)(load1(nb7, c)), o2);
    o = fma(w8, (float4)(load1(nb8, c)), o);
    o = (o + o2) * mult;
    store1(d0, c, o.s0);
    store1(d1, c, o.s1);
    store1(d2, c, o.s2);
    store1(d3, c, o.s3);
  }
}

// With -DPAIR=1 a second target shares the mask's weights: the iterations' disparity (1 channel,
// times 2) and info (4 channels) are upsampled with the same mask, whose 36 exponentials were
// most of each of the two launches (Zen 3: 1 channel 3.2 ms, 4 channels 4.0 ms at 544x960).
#ifndef PAIR
#define PAIR 0
#endif
#if PAIR
#define CONVEX_PAIR_ARGS                                                                  \
  , __global const store_t *x2, int x2_off, int x2_ld, int C2, float mult2, __global store_t *y2, \
      int y2_off, int y2_ld
#else
#define CONVEX_PAIR_ARGS
#endif

// The targets' channel counts as build options, -DCONVEX_C (and -DCONVEX_C2 with PAIR; the
// launcher sets them, equal to the C and C2 arguments): the blends' chunk loops then resolve at
// compile time, and the weights stay in registers across them. Zen 3, the network's pair
// (1 + 4 channels at 272x480), 6 alternating runs: median 3.8 ms against 5.2 with the counts as
// arguments. Without the options the arguments serve.
#ifndef CONVEX_C
#define CONVEX_C C
#endif
#ifndef CONVEX_C2
#define CONVEX_C2 C2
#endif
__kernel void convex_upsample_cpu(CONVEX_ARGS CONVEX_PAIR_ARGS) {
  // Grid (column, row, image): no divisions of a flat index.
  const int xx = get_global_id(0), yy = get_global_id(1), n = get_global_id(2);
  if (xx >= W) return;
  const size_t p = ((size_t)n * H + yy) * W + xx;
  __global const store_t* mp = mask + p * m_ld + m_off;

  // Mask channel 4k + s holds neighbour k, sub-pixel s = 2a + b: the 36 logits are two float16
  // (neighbours 0-3 and 4-7, four sub-pixels each) and a float4 (neighbour 8), and the four
  // nine-way softmaxes run on those: the sub-pixels' maxima by folding the halves, 2 x 16 + 4
  // exponentials where nine float4 ones (a third of the lanes of an AVX2 register pair each)
  // made the 1-channel disparity upsampling run at 14 % of the copy bandwidth (Zen 3).
  const float16 la = scale * loadv16(0, mp), lb = scale * loadv16(0, mp + 16);
  const float4 lc = scale * loadv4(0, mp + 32);
  // Maxima as compares and selects (one vmaxps each; fmax's NaN rule adds a compare and a blend).
#define MAX_SEL(a, b) ((a) > (b) ? (a) : (b))
  const float8 ma8 = MAX_SEL(la.lo, la.hi), mb8 = MAX_SEL(lb.lo, lb.hi);
  const float4 mx = MAX_SEL(MAX_SEL(MAX_SEL(ma8.lo, ma8.hi), MAX_SEL(mb8.lo, mb8.hi)), lc);
#undef MAX_SEL
  const float16 mx16 = (float16)(mx, mx, mx, mx);
  const float16 ea = exp16_nonpos(la - mx16), eb = exp16_nonpos(lb - mx16);
  const float4 ec = exp4_nonpos(lc - mx);
  // The sum in the same order as before: ((w0 + w1) + (w2 + w3)) + ((w4 + w5) + (w6 + w7)) + w8.
  const float4 den = (((ea.s0123 + ea.s4567) + (ea.s89ab + ea.scdef)) +
                      ((eb.s0123 + eb.s4567) + (eb.s89ab + eb.scdef))) +
                     ec;
  // The normalised weights, once for both targets (each multiplies its sums by its own mult:
  // for the network's 2 and 1 the same bits as weights scaled by mult / den). Neighbours outside
  // the map get 0: the padded zeros keep their share of the denominator.
  const float4 inv = 1.0f / den;
  const float rv0 = yy > 0 ? 1.f : 0.f, rv2 = yy < H - 1 ? 1.f : 0.f;
  const float cv0 = xx > 0 ? 1.f : 0.f, cv2 = xx < W - 1 ? 1.f : 0.f;
  const float16 wa = ea * (float16)(inv * (rv0 * cv0), inv * rv0, inv * (rv0 * cv2), inv * cv0);
  const float16 wb = eb * (float16)(inv, inv * cv2, inv * (rv2 * cv0), inv * rv2);
  const float4 wc = ec * (inv * (rv2 * cv2));
  convex_blend_cpu(wa, wb, wc, mult, n, yy, xx, H, W, x, x_off, x_ld, CONVEX_C, y, y_off, y_ld);
#if PAIR
  convex_blend_cpu(wa, wb, wc, mult2, n, yy, xx, H, W, x2, x2_off, x2_ld, CONVEX_C2, y2, y2_off,
                   y2_ld);
#endif
}

__kernel void convex_upsample_gpu(CONVEX_ARGS) {
  const int e = get_global_id(0);
  const int Wo = 2 * W;
  if (e >= N * 4 * H * W * C) return;
  const int c = e % C, q = e / C;
  const int ox = q % Wo, t = q / Wo, oy = t % (2 * H), n = t / (2 * H);
  const int yy = oy >> 1, xx = ox >> 1, s = ((oy & 1) << 1) | (ox & 1);
  __global const store_t* mp = mask + (((size_t)n * H + yy) * W + xx) * m_ld + m_off + s;
  float m = scale * load1(mp, 0);
  for (int k = 1; k < 9; ++k) m = fmax(m, scale * load1(mp, 4 * k));
  float sum = 0.f, acc = 0.f;
  for (int k = 0; k < 9; ++k) {
    const float w = exp_poly(scale * load1(mp, 4 * k) - m);
    sum += w;
    const int sy = yy + k / 3 - 1, sx = xx + k % 3 - 1;
    if (sy >= 0 && sy < H && sx >= 0 && sx < W)
      acc += w * load1(x, (((size_t)n * H + sy) * W + sx) * x_ld + x_off + c);
  }
  store1(y, (size_t)q * y_ld + y_off + c, mult * acc / sum);
}
