// Tiled inference: cutting a tile out of a larger map at an origin the host sets per tile (a
// 3-float tensor (row, column, multiplicity) written before each tile, so the kernels and their
// arguments stay fixed), and blending a tile's outputs back with a window, as the official
// inference(size=...) does. The official loop visits some tiles twice (at the far edges); the
// multiplicity blends such a tile with that weight instead of running it again.
// The origin and the accumulators are float whatever the storage (host/ops/tiling.hpp says why).

// dst[y, x, c] = src[oy + y, ox + x, c] for the th x tw tile at (oy, ox) = (org[0], org[1]).
__kernel void crop_at(__global const store_t* src, int src_w, __global const float* org,
                      __global store_t* dst, int th, int tw, int C) {
  const int c = get_global_id(0), x = get_global_id(1), y = get_global_id(2);
  if (c >= C || x >= tw || y >= th) return;
  const int oy = (int)org[0], ox = (int)org[1];
  store1(dst, ((size_t)y * tw + x) * C + c,
         load1(src, ((size_t)(oy + y) * src_w + ox + x) * C + c));
}

// acc[oy + y, ox + x, c] += m * tile[y, x, c] * window[y, x], (oy, ox, m) = org[0..2]; with
// tile = the window and window = ones (C == 1) this accumulates the weights.
__kernel void blend_at(__global const store_t* tile, __global const store_t* window,
                       __global const float* org, __global float* acc, int acc_w, int th, int tw,
                       int C) {
  const int c = get_global_id(0), x = get_global_id(1), y = get_global_id(2);
  if (c >= C || x >= tw || y >= th) return;
  const int oy = (int)org[0], ox = (int)org[1];
  const size_t t = (size_t)y * tw + x;
  const size_t a = ((size_t)(oy + y) * acc_w + ox + x) * C + c;
  acc[a] += org[2] * load1(tile, t * C + c) * load1(window, t);
}

// y[p, c] = x[p, c] / w[p] over n pixels of C channels.
__kernel void divide_by(__global const float* x, __global const float* w, __global store_t* y,
                        int n, int C) {
  const int c = get_global_id(0), p = get_global_id(1);
  if (c >= C || p >= n) return;
  store1(y, (size_t)p * C + c, x[(size_t)p * C + c] / w[p]);
}

// x = 0 over n values (accumulators before the first tile).
__kernel void zero(__global float* x, int n) {
  const int i = get_global_id(0);
  if (i < n) x[i] = 0.0f;
}
