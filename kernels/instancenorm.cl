// InstanceNorm2d without affine parameters over channels-last [N, H, W, C] data: each (sample,
// channel) is normalised with its own mean and biased variance over the H*W pixels,
//   y = act((x - mean) / sqrt(var + eps)),
// in three steps so that large maps reduce in parallel and a later consumer can read the
// statistics:
//  - instnorm_partial: one work-item per (block of pixels, sample) computes the block's mean and
//    M2 = sum((x - mean)^2) of every channel, 16 at a time, in two passes over the block, which
//    stays in the core's cache (one work-item per 16-channel chunk read every third 64-byte line
//    of a 48-channel map and left the others to another core: 0.65 ms for a 136x240x48 map
//    against 0.58 for its copy, Zen 3).
//    The second pass also sums d = x - m, the part of the mean that m's rounding lost
//    (corrected two-pass), so mean and M2 stay accurate when the spread is tiny against the
//    mean (channels around 3.0 with a variance of 2e-5 occur in the network).
//    With a single block it writes the final statistics directly (FINAL mode, no combine step).
//  - instnorm_combine: one work-item per (channel, sample) merges the blocks, again in two
//    passes: first the mean of the block means relative to block 0's mean (differences of
//    nearby floats are exact), then M2 = sum(M2_b + n_b * (mean_b - mean)^2). This is Chan's
//    pairwise formula written as one exact sum instead of a chain of roundings.
//  - instnorm_apply: one work-item per (16 pixels, sample), all channels, vectorised over them,
//    optionally fused with an activation (`act`, ACT_*: an argument, so that the three kernels
//    share one program whatever the activation; a program costs PoCL 1 s or more to build).
//    One work-item per 16-channel chunk instead read every third 64-byte line of a 48-channel
//    map per work-group, and the lines the prefetchers brought along were wasted: a third of the
//    copy bandwidth.
//
// Statistics tensor [N, 1, 1, 2C]: mean[0..C) then rstd[0..C) per sample.
// Partial tensor [N, 1, nblocks, 2C]: block mean[0..C) then block M2[0..C).
// Both are float whatever the storage: half would round a mean to 11 bits (a channel around 3.0
// with a spread of 0.0045 would lose a fifth of it) and a block's M2 overflows half above 65504.

// Pixels per work-item of the apply kernel (a launcher constant too).
#define APPLY_PIXELS 16

// Channels [c0, c0 + 16) of one block, given their sum over the block's cnt pixels: the second
// pass around the first mean m, then o[c] = mean and o[C + c] = M2 (or 1 / sqrt(var + eps) when
// final_stats).
inline void chunk_stats(__global const store_t* xb, int C, int cnt, int c0, float16 sum,
                        __global float* o, int final_stats, float eps) {
  const float16 m = sum / (float)cnt;
  float16 s1 = (float16)(0.0f), s2 = (float16)(0.0f);
  for (int p = 0; p < cnt; ++p) {
    const float16 d = loadv16(0, xb + (size_t)p * C + c0) - m;
    s1 += d;
    s2 = fma(d, d, s2);
  }
  // sum((d - s1/n)^2) = sum(d^2) - s1^2/n
  const float16 m2 = fmax(s2 - s1 * (s1 / (float)cnt), 0.0f);
  vstore16(m + s1 / (float)cnt, 0, o + c0);
  vstore16(final_stats ? 1.0f / sqrt(m2 / (float)cnt + eps) : m2, 0, o + C + c0);
}

__kernel void instnorm_partial(__global const store_t* x, __global float* out, int HW, int C,
                               int block, int final_stats, float eps) {
  const int b = get_global_id(0);
  const int n = get_global_id(1);
  const int p0 = b * block;
  if (p0 >= HW) return;
  const int cnt = min(block, HW - p0);
  const int nblocks = (HW + block - 1) / block;
  __global const store_t* xb = x + ((size_t)n * HW + p0) * C;
  __global float* o = out + ((size_t)n * nblocks + b) * 2 * C;
  const int cv = C / 16 * 16;
  if (cv > 64) {
    // More channels than four float16 accumulators hold: the first pass chunk by chunk.
    for (int c0 = 0; c0 < cv; c0 += 16) {
      float16 sum = (float16)(0.0f);
      for (int p = 0; p < cnt; ++p) sum += loadv16(0, xb + (size_t)p * C + c0);
      chunk_stats(xb, C, cnt, c0, sum, o, final_stats, eps);
    }
  } else if (cv > 0) {
    // First pass over memory pixel by pixel, all of a pixel's channels at once, so that the
    // block streams in address order: chunk by chunk, each load waited on memory (82 % of the
    // kernel's samples on the first pass's add, perf, Zen 3).
    float16 sum0 = (float16)(0.0f), sum1 = sum0, sum2 = sum0, sum3 = sum0;
    for (int p = 0; p < cnt; ++p) {
      __global const store_t* xp = xb + (size_t)p * C;
      sum0 += loadv16(0, xp);
      if (cv > 16) sum1 += loadv16(0, xp + 16);
      if (cv > 32) sum2 += loadv16(0, xp + 32);
      if (cv > 48) sum3 += loadv16(0, xp + 48);
    }
    chunk_stats(xb, C, cnt, 0, sum0, o, final_stats, eps);
    if (cv > 16) chunk_stats(xb, C, cnt, 16, sum1, o, final_stats, eps);
    if (cv > 32) chunk_stats(xb, C, cnt, 32, sum2, o, final_stats, eps);
    if (cv > 48) chunk_stats(xb, C, cnt, 48, sum3, o, final_stats, eps);
  }
  for (int c = cv; c < C; ++c) {
    float s = 0.0f;
    for (int p = 0; p < cnt; ++p) s += load1(xb, (size_t)p * C + c);
    const float m = s / cnt;
    float s1 = 0.0f, s2 = 0.0f;
    for (int p = 0; p < cnt; ++p) {
      const float d = load1(xb, (size_t)p * C + c) - m;
      s1 += d;
      s2 = fma(d, d, s2);
    }
    const float m2 = fmax(s2 - s1 * (s1 / cnt), 0.0f);
    o[c] = m + s1 / cnt;
    o[C + c] = final_stats ? 1.0f / sqrt(m2 / cnt + eps) : m2;
  }
}

__kernel void instnorm_combine(__global const float* partial, __global float* stats, int HW, int C,
                               int block, float eps) {
  const int c = get_global_id(0);
  const int n = get_global_id(1);
  if (c >= C) return;
  const int nblocks = (HW + block - 1) / block;
  __global const float* pp = partial + (size_t)n * nblocks * 2 * C;
  const float ref = pp[c];
  float acc = 0.0f;
  for (int b = 0; b < nblocks; ++b) {
    const int cnt = min(block, HW - b * block);
    acc = fma((float)cnt, pp[(size_t)b * 2 * C + c] - ref, acc);
  }
  const float dbar = acc / HW;
  float m2 = 0.0f;
  for (int b = 0; b < nblocks; ++b) {
    const int cnt = min(block, HW - b * block);
    const float e = (pp[(size_t)b * 2 * C + c] - ref) - dbar;
    m2 += fma((float)cnt * e, e, pp[(size_t)b * 2 * C + C + c]);
  }
  stats[(size_t)n * 2 * C + c] = ref + dbar;
  stats[(size_t)n * 2 * C + C + c] = 1.0f / sqrt(m2 / HW + eps);
}

__kernel void instnorm_apply(__global const store_t* x, __global const float* stats,
                             __global store_t* y, int HW, int C, int act) {
  const int p0 = get_global_id(0) * APPLY_PIXELS;
  const int n = get_global_id(1);
  if (p0 >= HW) return;
  const int cnt = min(APPLY_PIXELS, HW - p0);
  __global const float* st = stats + (size_t)n * 2 * C;
  const size_t base = ((size_t)n * HW + p0) * C;
  __global const store_t* xb = x + base;
  __global store_t* yb = y + base;
  const int cv = C / 16 * 16;
  // The work-item's pixels are one contiguous run of cnt * C values, read and written in order.
  for (int p = 0; p < cnt; ++p) {
    __global const store_t* xr = xb + (size_t)p * C;
    __global store_t* yr = yb + (size_t)p * C;
    for (int c = 0; c < cv; c += 16) {
      const float16 v = (loadv16(0, xr + c) - vload16(0, st + c)) * vload16(0, st + C + c);
      storev16(apply_act16(v, act), 0, yr + c);
    }
    for (int c = cv; c < C; ++c) store1(yr, c, apply_act((load1(xr, c) - st[c]) * st[C + c], act));
  }
}
