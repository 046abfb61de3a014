// Convex x2 upsampling fused with its softmax (RAFT-style, as in WAFT's convex_upsample):
//   out[n, 2y+a, 2x+b, c] = mult * sum_k softmax_k(scale * mask[n, y, x, 4k + 2a + b])
//                                  * x_pad[n, y + ky - 1, x + kx - 1, c],   k = 3 ky + kx,
// x_pad zero-padded by one pixel. The padded zeros keep their share of the softmax (the weights
// are normalised over all nine neighbours, then the missing ones contribute nothing), which is
// what pulls values at the border towards 0 in the official code.
// Inputs: x channels [x_off, x_off + C) of a tensor with x_ld channels, mask channels
// [m_off, m_off + 36) of a tensor with m_ld channels, both at H x W; output at channel offset
// y_off of a [N, 2H, 2W, y_ld] tensor.
//  - convex_upsample_cpu: a work-item per run of four low-resolution pixels of a row. The 4 x 36
//    weights are computed once (max-subtracted softmaxes, the run's pixels and sub-pixels side by
//    side in float16), then one channel (the disparity) and four (the info) are blended for the
//    four pixels at once, other counts pixel by pixel in float16, float4 and single-channel
//    chunks, each neighbour's loaded once and blended into the four outputs. With -DPAIR=1 the
//    same weights also blend a second input into a second output.
//  - convex_upsample_gpu: a work-item per output element, channel fastest; each recomputes its
//    sub-pixel's nine-way softmax (the mask values are shared by neighbouring work-items and hit
//    the cache).

#define CONVEX_ARGS                                                                               \
  __global const store_t *x, int x_off, int x_ld, int C, __global const store_t *mask, int m_off, \
      int m_ld, int N, int H, int W, float scale, float mult, __global store_t *y, int y_off,     \
      int y_ld

// One pixel of one target of convex_upsample_cpu: channels [x_off, x_off + C) of x around
// low-resolution pixel (yy, xx) blended with its nine neighbours' normalised weights w0..w8 (the
// four sub-pixels' lanes; 0 for neighbours outside the map), times mult, into channel y_off of
// y. WAFT_INLINE: PoCL had left the per-pixel blend a call, its vector arguments passed through
// the stack (the 1-channel case, then blended here, 3.9 ms against 3.2 inline, Zen 3).
WAFT_INLINE void convex_blend_pixel(float4 w0, float4 w1, float4 w2, float4 w3, float4 w4,
                                    float4 w5, float4 w6, float4 w7, float4 w8, float mult, int n,
                                    int yy, int xx, int H, int W, __global const store_t* x,
                                    int x_off, int x_ld, int C, __global store_t* y, int y_off,
                                    int y_ld) {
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
// (REP4 as one shuffle: PoCL built the vector literal of four splats as seven instructions.)
#define REP4(w) shuffle((w), (uint16)(0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3))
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
  // Single channels (the tails): the four sub-pixels at once, each neighbour's float4 of
  // weights times its value (a broadcast load), in two chains of FMAs (the order of
  // convex_blend_run's 1-channel blend, lane for lane).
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

// One target of convex_upsample_cpu for its run of four pixels x0..x0+3 (`valid` of them inside
// the row), the weights w0..w8 of the nine neighbours with lane 4 j + s for pixel x0 + j,
// sub-pixel s.
//  - One channel (C == 1, the disparity): the four pixels at once, a float16 lane per output.
//    A neighbour's values for the four pixels are lanes kx..kx+3 of the six values of its row
//    around the run (x0 - 1 .. x0 + 4, clamped to the map: their weight is 0 outside), each
//    repeated over its pixel's four sub-pixels by one shuffle. Outputs row by row: lanes
//    0,1,4,5,.. are the upper output row's eight values, in order (2 (x0 + j) + b).
//  - Four channels (the info): below, four float16 outputs of two pixels' two sub-pixels each.
//  - Other counts: pixel by pixel (convex_blend_pixel).
WAFT_INLINE void convex_blend_run(float16 w0, float16 w1, float16 w2, float16 w3, float16 w4,
                                  float16 w5, float16 w6, float16 w7, float16 w8, float mult,
                                  int n, int yy, int x0, int valid, int H, int W,
                                  __global const store_t* x, int x_off, int x_ld, int C,
                                  __global store_t* y, int y_off, int y_ld) {
  // The run's neighbour rows and columns x0 - 1 .. x0 + 4, clamped to the map (their weights are
  // 0 outside), and its two output rows, for both vector paths below.
  __global const store_t* img = x + (size_t)n * H * W * x_ld + x_off;
  const int ya = max(yy - 1, 0), yb = min(yy + 1, H - 1);
  const int q0 = max(x0 - 1, 0), q1 = x0, q2 = min(x0 + 1, W - 1), q3 = min(x0 + 2, W - 1),
            q4 = min(x0 + 3, W - 1), q5 = min(x0 + 4, W - 1);
  __global store_t* d0 = y + (((size_t)n * 2 * H + 2 * yy) * 2 * W + 2 * x0) * y_ld + y_off;
  __global store_t* d1 = d0 + (size_t)2 * W * y_ld;
  if (C == 1) {
#define ROW6(r)                                                                              \
  (float8)(load1(img, ((size_t)(r)*W + q0) * x_ld), load1(img, ((size_t)(r)*W + q1) * x_ld), \
           load1(img, ((size_t)(r)*W + q2) * x_ld), load1(img, ((size_t)(r)*W + q3) * x_ld), \
           load1(img, ((size_t)(r)*W + q4) * x_ld), load1(img, ((size_t)(r)*W + q5) * x_ld), \
           0.f, 0.f)
    const float8 ra = ROW6(ya), rm = ROW6(yy), rb = ROW6(yb);
#undef ROW6
#define SPREAD(v, kx)                                                                           \
  shuffle((v), (uint16)(kx, kx, kx, kx, kx + 1, kx + 1, kx + 1, kx + 1, kx + 2, kx + 2, kx + 2, \
                        kx + 2, kx + 3, kx + 3, kx + 3, kx + 3))
    float16 o = w0 * SPREAD(ra, 0), o2 = w1 * SPREAD(ra, 1);
    o = fma(w2, SPREAD(ra, 2), o);
    o2 = fma(w3, SPREAD(rm, 0), o2);
    o = fma(w4, SPREAD(rm, 1), o);
    o2 = fma(w5, SPREAD(rm, 2), o2);
    o = fma(w6, SPREAD(rb, 0), o);
    o2 = fma(w7, SPREAD(rb, 1), o2);
    o = fma(w8, SPREAD(rb, 2), o);
#undef SPREAD
    o = (o + o2) * mult;
    const float8 up = shuffle(o, (uint8)(0, 1, 4, 5, 8, 9, 12, 13));
    const float8 dn = shuffle(o, (uint8)(2, 3, 6, 7, 10, 11, 14, 15));
    if (valid == 4 && y_ld == 1) {
      storev8(up, 0, d0);
      storev8(dn, 0, d1);
    } else {
#define PUT(i, lane)                       \
  if ((i) < 2 * valid) {                   \
    store1(d0, (size_t)(i)*y_ld, up.lane); \
    store1(d1, (size_t)(i)*y_ld, dn.lane); \
  }
      PUT(0, s0) PUT(1, s1) PUT(2, s2) PUT(3, s3) PUT(4, s4) PUT(5, s5) PUT(6, s6) PUT(7, s7)
#undef PUT
    }
    return;
  }
  if (C == 4) {
    // Four channels (the iterations' info): output vectors of two pixels' two sub-pixels of one
    // output row each, lanes (j, b, c) in output order, so that the four of a run are stored as
    // four float16 when the output holds just these channels: a neighbour's values for pixels
    // 2 h and 2 h + 1 repeated over b, times its weights for sub-pixel 2 a + b repeated over c
    // (one shuffle each). Pixel by pixel this was 60-odd instructions a pixel, most of them
    // building each neighbour's weight vector.
#define COL4(r, q) loadv4(0, img + ((size_t)(r)*W + (q)) * x_ld)
#define VALS(r, qa, qb)                                                                        \
  shuffle2(COL4(r, qa), COL4(r, qb), (uint16)(0, 1, 2, 3, 0, 1, 2, 3, 4, 5, 6, 7, 4, 5, 6, 7))
    // nb<k>_<h>: neighbour k's values for pixels 2 h, 2 h + 1 (columns q<kx + 2 h> and
    // q<kx + 2 h + 1> of the row, kx = k % 3).
#define VROW(ka, kb, kc, r)                                                 \
  const float16 nb##ka##_0 = VALS(r, q0, q1), nb##ka##_1 = VALS(r, q2, q3); \
  const float16 nb##kb##_0 = VALS(r, q1, q2), nb##kb##_1 = VALS(r, q3, q4); \
  const float16 nb##kc##_0 = VALS(r, q2, q3), nb##kc##_1 = VALS(r, q4, q5);
    VROW(0, 1, 2, ya) VROW(3, 4, 5, yy) VROW(6, 7, 8, yb)
#undef VROW
#undef VALS
#undef COL4
    // Neighbour k's weights for output row a, pixels 2 h, 2 h + 1: lane (j, b, c) takes lane
    // 4 (2 h + j) + 2 a + b of w<k>.
#define WSEL(w, a, h)                                                               \
  shuffle((w), (uint16)(8 * h + 2 * a, 8 * h + 2 * a, 8 * h + 2 * a, 8 * h + 2 * a, \
                        8 * h + 2 * a + 1, 8 * h + 2 * a + 1, 8 * h + 2 * a + 1,    \
                        8 * h + 2 * a + 1, 8 * h + 4 + 2 * a, 8 * h + 4 + 2 * a,    \
                        8 * h + 4 + 2 * a, 8 * h + 4 + 2 * a, 8 * h + 5 + 2 * a,    \
                        8 * h + 5 + 2 * a, 8 * h + 5 + 2 * a, 8 * h + 5 + 2 * a))
    // The order of convex_blend_pixel's 4-channel blend: w0 v0, then FMAs over k = 1..8.
#define TAPW(k, a, h, acc) fma(WSEL(w##k, a, h), nb##k##_##h, acc)
#define BLEND4(a, h)                                                                           \
  (mult *                                                                                      \
   TAPW(8, a, h,                                                                               \
        TAPW(7, a, h,                                                                          \
             TAPW(6, a, h,                                                                     \
                  TAPW(5, a, h,                                                                \
                       TAPW(4, a, h,                                                           \
                            TAPW(3, a, h,                                                      \
                                 TAPW(2, a, h, TAPW(1, a, h, WSEL(w0, a, h) * nb0_##h)))))))))
    const float16 o00 = BLEND4(0, 0), o01 = BLEND4(0, 1), o10 = BLEND4(1, 0), o11 = BLEND4(1, 1);
#undef BLEND4
#undef TAPW
#undef WSEL
    if (valid == 4 && y_ld == 4) {
      storev16(o00, 0, d0);
      storev16(o01, 0, d0 + 16);
      storev16(o10, 0, d1);
      storev16(o11, 0, d1 + 16);
    } else {
      // Output pixel 2 (2 h + j) + b of each row, if pixel 2 h + j is in the row.
#define PUT4(h, j, b, L)                                                \
  if (2 * (h) + (j) < valid) {                                          \
    storev4(o0##h.L, 0, d0 + (size_t)(4 * (h) + 2 * (j) + (b)) * y_ld); \
    storev4(o1##h.L, 0, d1 + (size_t)(4 * (h) + 2 * (j) + (b)) * y_ld); \
  }
      PUT4(0, 0, 0, s0123) PUT4(0, 0, 1, s4567) PUT4(0, 1, 0, s89ab) PUT4(0, 1, 1, scdef)
      PUT4(1, 0, 0, s0123) PUT4(1, 0, 1, s4567) PUT4(1, 1, 0, s89ab) PUT4(1, 1, 1, scdef)
#undef PUT4
    }
    return;
  }
#define PIXEL(j, L)                                                                       \
  if ((j) < valid)                                                                        \
    convex_blend_pixel(w0.L, w1.L, w2.L, w3.L, w4.L, w5.L, w6.L, w7.L, w8.L, mult, n, yy, \
                       x0 + (j), H, W, x, x_off, x_ld, C, y, y_off, y_ld);
  PIXEL(0, s0123) PIXEL(1, s4567) PIXEL(2, s89ab) PIXEL(3, scdef)
#undef PIXEL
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
// A work-item per run of four low-resolution pixels of a row (the launcher's kRun), so that every
// vector holds the four pixels' four sub-pixels (lane 4 j + s): the
// nine-way softmaxes run as nine full float16 exponentials and elementwise maxima and sums over
// the neighbours, where a work-item per pixel held its 36 logits as two float16 and a float4
// (horizontal folds for the maxima and sums, a float4 exponential, scalar addressing for every
// pixel): Zen 5, `waft-bench-ops memory`, see bench/RESULTS.md (twenty-fifth session). Pixels
// of the run past the row's end read the run's first pixel's mask and store nothing.
__kernel void convex_upsample_cpu(CONVEX_ARGS CONVEX_PAIR_ARGS) {
  // Grid (run, row, image): no divisions of a flat index.
  const int x0 = 4 * get_global_id(0), yy = get_global_id(1), n = get_global_id(2);
  if (x0 >= W) return;
  const int valid = min(W - x0, 4);
  const size_t p = ((size_t)n * H + yy) * W + x0;
  __global const store_t* m0 = mask + p * m_ld + m_off;
  __global const store_t* m1 = m0 + (valid > 1 ? m_ld : 0);
  __global const store_t* m2 = m0 + (valid > 2 ? 2 * m_ld : 0);
  __global const store_t* m3 = m0 + (valid > 3 ? 3 * m_ld : 0);

  // The run two runs ahead: its mask lines arrive while this run's exponentials are computed.
  prefetch_bytes(m0 + 8 * m_ld, 4 * m_ld * (int)sizeof(store_t));

  // Mask channel 4k + s holds neighbour k, sub-pixel s = 2a + b: neighbour k's logits for the
  // run are four float4 loads.
#define LOGITS(k)                                                                       \
  const float16 l##k = scale * (float16)(loadv4(0, m0 + 4 * k), loadv4(0, m1 + 4 * k),  \
                                         loadv4(0, m2 + 4 * k), loadv4(0, m3 + 4 * k));
  LOGITS(0) LOGITS(1) LOGITS(2) LOGITS(3) LOGITS(4) LOGITS(5) LOGITS(6) LOGITS(7) LOGITS(8)
#undef LOGITS
  // Maxima as compares and selects (one vmaxps each; fmax's NaN rule adds a compare and a blend).
#define MAX_SEL(a, b) ((a) > (b) ? (a) : (b))
  const float16 mx = MAX_SEL(MAX_SEL(MAX_SEL(MAX_SEL(l0, l1), MAX_SEL(l2, l3)),
                                     MAX_SEL(MAX_SEL(l4, l5), MAX_SEL(l6, l7))),
                             l8);
#undef MAX_SEL
#define EXPS(k) const float16 e##k = exp16_nonpos(l##k - mx);
  EXPS(0) EXPS(1) EXPS(2) EXPS(3) EXPS(4) EXPS(5) EXPS(6) EXPS(7) EXPS(8)
#undef EXPS
  const float16 den = (((e0 + e1) + (e2 + e3)) + ((e4 + e5) + (e6 + e7))) + e8;
  // The normalised weights, once for both targets (each multiplies its sums by its own mult:
  // for the network's 2 and 1 the same bits as weights scaled by mult / den). Neighbours outside
  // the map get 0: the padded zeros keep their share of the denominator.
  const float16 inv = 1.0f / den;
  const float rv0 = yy > 0 ? 1.f : 0.f, rv2 = yy < H - 1 ? 1.f : 0.f;
  const int16 col = x0 + (int16)(0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3);
  const float16 cv0 = select((float16)0.f, (float16)1.f, col > 0);
  const float16 cv2 = select((float16)0.f, (float16)1.f, col < W - 1);
  const float16 w0 = e0 * (inv * (rv0 * cv0)), w1 = e1 * (inv * rv0), w2 = e2 * (inv * (rv0 * cv2));
  const float16 w3 = e3 * (inv * cv0), w4 = e4 * inv, w5 = e5 * (inv * cv2);
  const float16 w6 = e6 * (inv * (rv2 * cv0)), w7 = e7 * (inv * rv2), w8 = e8 * (inv * (rv2 * cv2));
  convex_blend_run(w0, w1, w2, w3, w4, w5, w6, w7, w8, mult, n, yy, x0, valid, H, W, x, x_off,
                   x_ld, CONVEX_C, y, y_off, y_ld);
#if PAIR
  convex_blend_run(w0, w1, w2, w3, w4, w5, w6, w7, w8, mult2, n, yy, x0, valid, H, W, x2, x2_off,
                   x2_ld, CONVEX_C2, y2, y2_off, y2_ld);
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
