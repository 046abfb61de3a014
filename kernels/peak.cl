// Device ceilings for the roofline (host/peak.cpp): FP32 FMA throughput and copy bandwidth.
// Nothing here is used by the network; waft-bench divides each kernel family's speed by these.

// PEAK_T is the per-work-item vector type, PEAK_LANES its width and PEAK_CHAINS the number of
// independent FMA chains (host/peak.cpp picks them from the device): on a CPU one vector
// register per chain (float16 on AVX-512, float8 on AVX2), plain float on GPUs, where the lanes
// come from the work-items. Chains in named variables (an array of vectors is spilled to the
// stack by PoCL), enough to cover the FMA latency (4 cycles on 2 pipes: 8 in flight) while the
// chains and the 2 operands stay within the vector registers: 16 of 32 zmm, 12 of 16 ymm (16
// float16 chains on AVX2 were 32 ymm, spilled: 64 GFLOP/s where the native loop made 177).
// x = x * a + b with a slightly below 1 keeps every value finite whatever the iteration count;
// a and b are arguments so the compiler cannot fold the chain. The sum is stored so that no
// chain is dead.
#ifndef PEAK_T
#define PEAK_T float16
#define PEAK_LANES 16
#endif
#ifndef PEAK_CHAINS
#define PEAK_CHAINS 16
#endif
#if PEAK_CHAINS == 16
#define FOR_CHAIN(X) \
  X(0) X(1) X(2) X(3) X(4) X(5) X(6) X(7) X(8) X(9) X(10) X(11) X(12) X(13) X(14) X(15)
#elif PEAK_CHAINS == 12
#define FOR_CHAIN(X) X(0) X(1) X(2) X(3) X(4) X(5) X(6) X(7) X(8) X(9) X(10) X(11)
#elif PEAK_CHAINS == 8
#define FOR_CHAIN(X) X(0) X(1) X(2) X(3) X(4) X(5) X(6) X(7)
#else
#error "PEAK_CHAINS must be 8, 12 or 16"
#endif

__kernel void peak_fma(int iters, float a, float b, __global float* out) {
  const PEAK_T va = (PEAK_T)(a), vb = (PEAK_T)(b);
  const PEAK_T s = (PEAK_T)((float)get_global_id(0) * 1e-6f);
#define CHAIN_INIT(c) PEAK_T x##c = s + 0.01f * (c + 1);
  FOR_CHAIN(CHAIN_INIT)
  for (int i = 0; i < iters; ++i) {
#define CHAIN_STEP(c) x##c = fma(x##c, va, vb);
    FOR_CHAIN(CHAIN_STEP)
  }
  PEAK_T t = (PEAK_T)(0.0f);
#define CHAIN_SUM(c) t += x##c;
  FOR_CHAIN(CHAIN_SUM)
#if PEAK_LANES == 1
  out[get_global_id(0)] = t;
#elif PEAK_LANES == 8
  vstore8(t, get_global_id(0), out);
#elif PEAK_LANES == 16
  vstore16(t, get_global_id(0), out);
#else
#error "PEAK_LANES must be 1, 8 or 16"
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
