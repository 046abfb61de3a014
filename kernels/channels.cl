// Channel-range copies between channels-last tensors with the same pixels (the concatenation
// fallback, and slices). dst[p, d_off + j] = src[p, s_off + j] for j in [0, count).
//  - copy_channels_cpu: one work-item per pixel, the run of channels copied with vload16/vload4
//    and a scalar tail (channels are contiguous in NHWC).
//  - copy_channels_gpu: one work-item per element, channel fastest, so that neighbouring
//    work-items touch neighbouring addresses.

__kernel void copy_channels_cpu(__global const store_t* src, int s_off, int s_ld, int count,
                                __global store_t* dst, int d_off, int d_ld, int pixels) {
  const int p = get_global_id(0);
  if (p >= pixels) return;
  copy_run(src + (size_t)p * s_ld + s_off, dst + (size_t)p * d_ld + d_off, count);
}

__kernel void copy_channels_gpu(__global const store_t* src, int s_off, int s_ld, int count,
                                __global store_t* dst, int d_off, int d_ld, int pixels) {
  const int e = get_global_id(0);
  if (e >= pixels * count) return;
  const int p = e / count, c = e - p * count;
  store1(dst, (size_t)p * d_ld + d_off + c, load1(src, (size_t)p * s_ld + s_off + c));
}
