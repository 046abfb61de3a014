// Device ceilings for the roofline (host/peak.cpp): FP32 FMA throughput and copy bandwidth.
// Nothing here is used by the network; waft-bench divides each kernel family's speed by these.

// PEAK_T is the per-work-item vector type: float16 on CPUs (one 512-bit register on AVX-512,
// two 256-bit ones on AVX2), plain float on GPUs, where the lanes come from the work-items.
#ifndef PEAK_T
#define PEAK_T float16
#define PEAK_LANES 16
#endif

// 16 independent FMA chains per work-item, in named variables (an array of vectors is spilled
// to the stack by PoCL): enough to cover the FMA latency (4 cycles) on 2 pipes (8 in flight)
// with room to spare, while 16 accumulators + 2 operands stay within 32 vector registers.
// x = x * a + b with a slightly below 1 keeps every value finite whatever the iteration count;
// a and b are arguments so the compiler cannot fold the chain. The sum is stored so that no
// chain is dead.
__kernel void peak_fma(int iters, float a, float b, __global float* out) {
  const PEAK_T va = (PEAK_T)(a), vb = (PEAK_T)(b);
  const PEAK_T s = (PEAK_T)((float)get_global_id(0) * 1e-6f);
  PEAK_T x0 = s + 0.01f, x1 = s + 0.02f, x2 = s + 0.03f, x3 = s + 0.04f;
  PEAK_T x4 = s + 0.05f, x5 = s + 0.06f, x6 = s + 0.07f, x7 = s + 0.08f;
  PEAK_T x8 = s + 0.09f, x9 = s + 0.10f, x10 = s + 0.11f, x11 = s + 0.12f;
  PEAK_T x12 = s + 0.13f, x13 = s + 0.14f, x14 = s + 0.15f, x15 = s + 0.16f;
  for (int i = 0; i < iters; ++i) {
    x0 = fma(x0, va, vb);
    x1 = fma(x1, va, vb);
    x2 = fma(x2, va, vb);
    x3 = fma(x3, va, vb);
    x4 = fma(x4, va, vb);
    x5 = fma(x5, va, vb);
    x6 = fma(x6, va, vb);
    x7 = fma(x7, va, vb);
    x8 = fma(x8, va, vb);
    x9 = fma(x9, va, vb);
    x10 = fma(x10, va, vb);
    x11 = fma(x11, va, vb);
    x12 = fma(x12, va, vb);
    x13 = fma(x13, va, vb);
    x14 = fma(x14, va, vb);
    x15 = fma(x15, va, vb);
  }
  const PEAK_T t = ((x0 + x1) + (x2 + x3)) + ((x4 + x5) + (x6 + x7)) + ((x8 + x9) + (x10 + x11)) +
                   ((x12 + x13) + (x14 + x15));
#if PEAK_LANES == 1
  out[get_global_id(0)] = t;
#else
  vstore16(t, get_global_id(0), out);
#endif
}

// dst = src, one float16 (64 bytes, a cache line) per work-item: consecutive work-items touch
// consecutive lines, so a work-group streams one contiguous block. Where the compiler is clang
// (PoCL), the stores are non-temporal, as a large memcpy's are: an ordinary store first reads
// the destination line (write-allocate), a third stream that would cost a third of the
// bandwidth and make this a measure of the store policy rather than of the memory.
#ifdef __has_builtin
#if __has_builtin(__builtin_nontemporal_store)
#define PEAK_NT_STORE 1
#endif
#endif
__kernel void peak_copy(__global const float* src, __global float* dst) {
  const size_t i = get_global_id(0);
#ifdef PEAK_NT_STORE
  __builtin_nontemporal_store(vload16(i, src), (__global float16*)dst + i);
#else
  vstore16(vload16(i, src), i, dst);
#endif
}
