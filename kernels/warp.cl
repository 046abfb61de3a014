// disp_warp: bilinear sampling of a channels-last feature map f [N, H, W, C] at positions shifted
// by a disparity map at the same resolution, with the official code's coordinate convention
// (its grid is normalised with align_corners=True but sampled with align_corners=False):
//   x_s = (j - d[n, i, j]) * W / (W - 1) - 0.5,   y_s = i * H / (H - 1) - 0.5
// (sx = W/(W-1) and sy = H/(H-1) come from the host). Zero padding: taps outside the map
// contribute 0 and the weights are not renormalised. Out-of-range taps read a clamped, valid
// address with weight 0 (no branches in the channel loop); x_s is clamped to [-2, W + 1] first,
// which changes nothing (every tap is outside either way) but keeps the integer conversion
// defined for huge or non-finite disparities.
//  - warp_cpu: a work-item per pixel, (column, row, image), vectorised over channels;
//  - warp_gpu: a work-item per element, channel fastest.
// The output is written at channel offset y_off of a tensor with y_ld channels (the network
// concatenates [fmap1, warped, net, disp]); the disparity is channel d_off of a tensor with d_ld
// channels.

#define WARP_ARGS                                                                                 \
  __global const store_t *f, int N, int H, int W, int C, __global const store_t *disp, int d_off, \
      int d_ld, float sx, float sy, __global store_t *y, int y_off, int y_ld

// floor(v) for |v| < 2^31 (here x_s in [-2, W + 1] and y_s in [-0.5, H - 0.5]): truncation,
// less one where that rounded up, the same value as floor's. PoCL's floor was a branchy software
// routine, called with warp_taps from every work-item (a 34x60x48 warp, in cache, took 160
// cycles a pixel on the Zen 5). Both variants take it: a GPU's floor is one instruction, this
// three, in a kernel bound by its memory traffic.
WAFT_INLINE float floor_small(float v) {
  const float t = (float)(int)v;
  return t > v ? t - 1.f : t;
}

// The four taps of pixel p = (n, i, j): offsets (in pixels, inside image n) and weights, zero
// when outside. WAFT_INLINE: PoCL had left it a call.
WAFT_INLINE void warp_taps(int p, int i, int j, int H, int W, __global const store_t* disp,
                           int d_off, int d_ld, float sx, float sy, int4* idx, float4* wt) {
  const float xs =
      clamp(((float)j - load1(disp, (size_t)p * d_ld + d_off)) * sx - 0.5f, -2.f, (float)W + 1.f);
  const float ys = (float)i * sy - 0.5f;
  const float fx = floor_small(xs), fy = floor_small(ys);
  const float lx = xs - fx, ly = ys - fy;
  const int x0 = (int)fx, y0 = (int)fy, x1 = x0 + 1, y1 = y0 + 1;
  const float vx0 = (x0 >= 0 && x0 < W) ? 1.f : 0.f, vx1 = (x1 >= 0 && x1 < W) ? 1.f : 0.f;
  const float vy0 = (y0 >= 0 && y0 < H) ? 1.f : 0.f, vy1 = (y1 >= 0 && y1 < H) ? 1.f : 0.f;
  const int cx0 = clamp(x0, 0, W - 1), cx1 = clamp(x1, 0, W - 1);
  const int cy0 = clamp(y0, 0, H - 1), cy1 = clamp(y1, 0, H - 1);
  *idx = (int4)(cy0 * W + cx0, cy0 * W + cx1, cy1 * W + cx0, cy1 * W + cx1);
  *wt = (float4)((1.f - ly) * (1.f - lx) * vy0 * vx0, (1.f - ly) * lx * vy0 * vx1,
                 ly * (1.f - lx) * vy1 * vx0, ly * lx * vy1 * vx1);
}

// warp_cpu's work-items are (j, i, n): a work-item per pixel from its row and column, without
// the three integer divisions of a flat index (a 136x240x48 warp ran at 19 % of the copy
// bandwidth on a Zen 3, waft-bench-ops memory).
__kernel void warp_cpu(WARP_ARGS) {
  const int j = get_global_id(0), i = get_global_id(1), n = get_global_id(2);
  if (j >= W || i >= H || n >= N) return;
  const int p = (n * H + i) * W + j;
  int4 idx;
  float4 w;
  warp_taps(p, i, j, H, W, disp, d_off, d_ld, sx, sy, &idx, &w);
  __global const store_t* base = f + (size_t)n * H * W * C;
  __global const store_t* p0 = base + (size_t)idx.s0 * C;
  __global const store_t* p1 = base + (size_t)idx.s1 * C;
  __global const store_t* p2 = base + (size_t)idx.s2 * C;
  __global const store_t* p3 = base + (size_t)idx.s3 * C;
  __global store_t* d = y + (size_t)p * y_ld + y_off;
  int c = 0;
  for (; c + 16 <= C; c += 16)
    storev16(w.s0 * loadv16(0, p0 + c) + w.s1 * loadv16(0, p1 + c) + w.s2 * loadv16(0, p2 + c) +
                 w.s3 * loadv16(0, p3 + c),
             0, d + c);
  for (; c + 4 <= C; c += 4)
    storev4(w.s0 * loadv4(0, p0 + c) + w.s1 * loadv4(0, p1 + c) + w.s2 * loadv4(0, p2 + c) +
                w.s3 * loadv4(0, p3 + c),
            0, d + c);
  for (; c < C; ++c)
    store1(d, c,
           w.s0 * load1(p0, c) + w.s1 * load1(p1, c) + w.s2 * load1(p2, c) + w.s3 * load1(p3, c));
}

__kernel void warp_gpu(WARP_ARGS) {
  const int e = get_global_id(0);
  if (e >= N * H * W * C) return;
  const int c = e % C, p = e / C;
  int4 idx;
  float4 w;
  warp_taps(p, (p / W) % H, p % W, H, W, disp, d_off, d_ld, sx, sy, &idx, &w);
  __global const store_t* base = f + (size_t)(p / (H * W)) * H * W * C + c;
  store1(y, (size_t)p * y_ld + y_off + c,
         w.s0 * load1(base, (size_t)idx.s0 * C) + w.s1 * load1(base, (size_t)idx.s1 * C) +
             w.s2 * load1(base, (size_t)idx.s2 * C) + w.s3 * load1(base, (size_t)idx.s3 * C));
}
