// LayerNorm over the channels of every pixel (token) of a channels-last tensor:
//   y[p, c] = (x[p, c] - mean_p) / sqrt(var_p + eps) * weight[c] + bias[c]
// with the biased variance, as torch.nn.LayerNorm over the last dimension.
//
// One work-item per row (pixel), vectorised over the row's contiguous channels with float16
// (a row of up to 1024 floats stays in L1 across the passes). The variance is the corrected
// two-pass one: pass 1 gives a first mean m; pass 2 sums d = x - m and d * d. x - m is exact
// for values near the mean (Sterbenz), so d carries the row's spread at full precision even
// when the mean is large (tokens around 100 with a spread of 0.1), and sum(d) / C is the part
// of the mean that m's rounding lost. The output uses ((x - m) - corr), never a rounded mean.

__kernel void layernorm_rows(__global const store_t* x, __global const store_t* weight,
                             __global const store_t* bias, __global store_t* y, int rows, int C,
                             float eps) {
  const int row = get_global_id(0);
  if (row >= rows) return;
  __global const store_t* xr = x + (size_t)row * C;
  __global store_t* yr = y + (size_t)row * C;
  const int cv = C & ~15;  // channels covered by whole float16 vectors

  float16 acc = (float16)(0.0f);
  for (int c = 0; c < cv; c += 16) acc += loadv16(0, xr + c);
  float sum = hsum16(acc);
  for (int c = cv; c < C; ++c) sum += load1(xr, c);
  const float m = sum / C;

  float16 acc1 = (float16)(0.0f), acc2 = (float16)(0.0f);
  for (int c = 0; c < cv; c += 16) {
    const float16 d = loadv16(0, xr + c) - m;
    acc1 += d;
    acc2 = fma(d, d, acc2);
  }
  float s1 = hsum16(acc1), s2 = hsum16(acc2);
  for (int c = cv; c < C; ++c) {
    const float d = load1(xr, c) - m;
    s1 += d;
    s2 = fma(d, d, s2);
  }
  const float corr = s1 / C;
  // sum((d - corr)^2) = sum(d^2) - C * corr^2; never negative in exact arithmetic.
  const float var = fmax(s2 / C - corr * corr, 0.0f);
  const float rstd = 1.0f / sqrt(var + eps);

  for (int c = 0; c < cv; c += 16) {
    const float16 d = (loadv16(0, xr + c) - m) - corr;
    storev16(fma(d * rstd, loadv16(0, weight + c), loadv16(0, bias + c)), 0, yr + c);
  }
  for (int c = cv; c < C; ++c)
    store1(yr, c, fma(((load1(xr, c) - m) - corr) * rstd, load1(weight, c), load1(bias, c)));
}
