// Device limits (issue 12): the tiled kernels' work-groups and local-memory tiles are chosen from
// what the device reports (Tuning::for_device on described devices), and parameters a device
// cannot take are refused by name when the graph is built, not left to the driver at enqueue.
#include <cstdlib>

#include "host/ops/attention.hpp"
#include "host/ops/gemm.hpp"
#include "tests/harness.hpp"

using namespace waft;

namespace {

// A GPU as clGetDeviceInfo would describe it; only the fields Tuning::for_device reads.
DeviceInfo gpu(size_t max_group, size_t items0, size_t items1, uint64_t local_bytes) {
  DeviceInfo d;
  d.name = "described GPU";
  d.device_class = DeviceClass::GPU;
  d.local_mem_is_dedicated = true;
  d.max_work_group_size = max_group;
  d.max_work_item_sizes[0] = items0;
  d.max_work_item_sizes[1] = items1;
  d.max_work_item_sizes[2] = 64;
  d.local_mem_bytes = local_bytes;
  d.native_float_width = 1;
  return d;
}

bool style_forced() {
  for (const char* v : {"WAFT_GEMM", "WAFT_CONV", "WAFT_ATTENTION"})
    if (const char* s = std::getenv(v); s && *s) return true;
  return false;
}

}  // namespace

TEST_CASE("device limits: tiles chosen from the reported work-group and local-memory limits") {
  if (style_forced()) {
    MESSAGE("skipped: WAFT_GEMM/WAFT_CONV/WAFT_ATTENTION override the choice under test");
    return;
  }
  struct Want {
    std::string what;
    DeviceInfo info;
    int tile;    // TM = TN; 0: CPU-style GEMM and convolutions
    int bq, bk;  // 0: CPU-style attention
  };
  const Want cases[] = {
      // 1024 work-items, 48 KiB (a desktop GPU): the largest tiles.
      {"large", gpu(1024, 1024, 1024, 48 << 10), 64, 32, 32},
      // Oclgrind --local-mem-size 16384 --max-wgsize 256: attention's 16 KiB still fits.
      {"16 KiB, 256", gpu(256, 256, 256, 16 << 10), 64, 32, 32},
      // 128 work-items: 64x64 (256) does not, 32x32 (64) does.
      {"128 work-items", gpu(128, 128, 128, 32 << 10), 32, 32, 32},
      // 8 work-items along each dimension: 32x32 tiles are 8x8 work-items; BQ down to 8.
      {"8x8 work-items", gpu(1024, 8, 8, 32 << 10), 32, 8, 32},
      // 4 KiB of local memory: 64x64 (8256 bytes) and 32x32 (4160) do not fit, 16x16 (2112)
      // does; attention 2 x 8 x 64 floats (4096 bytes).
      {"4 KiB", gpu(256, 256, 256, 4 << 10), 16, 32, 8},
      // 2 KiB: nothing tiled fits.
      {"2 KiB", gpu(256, 256, 256, 2 << 10), 0, 0, 0},
      // 4 work-items a group: nothing tiled fits.
      {"4 work-items", gpu(4, 4, 4, 32 << 10), 0, 0, 0},
  };
  for (const Want& w : cases) {
    CAPTURE(w.what);
    const Tuning t = Tuning::for_device(w.info);
    MESSAGE(w.what << ": " << t.describe());
    if (w.tile) {
      CHECK(t.gemm == KernelStyle::Tiled);
      CHECK(t.conv == KernelStyle::Tiled);
      CHECK(t.gemm_tm == w.tile);
      CHECK(t.gemm_tn == w.tile);
      CHECK(tiled_gemm_misfit(t, w.info).empty());
    } else {
      CHECK(t.gemm == KernelStyle::CPU);
      CHECK(t.conv == KernelStyle::CPU);
    }
    if (w.bq) {
      CHECK(t.attention == KernelStyle::Tiled);
      CHECK(t.attn_block_q == w.bq);
      CHECK(t.attn_block_k == w.bk);
      CHECK(tiled_attention_misfit(t, w.info).empty());
    } else {
      CHECK(t.attention == KernelStyle::CPU);
    }
  }
  // A CPU device keeps the CPU-style kernels whatever its limits.
  DeviceInfo cpu = gpu(4096, 4096, 4096, 4 << 20);
  cpu.device_class = DeviceClass::CPU;
  cpu.local_mem_is_dedicated = false;
  const Tuning t = Tuning::for_device(cpu);
  CHECK(t.gemm == KernelStyle::CPU);
  CHECK(t.attention == KernelStyle::CPU);
}

TEST_CASE("device limits: what each limit says when a described device misses it") {
  Tuning t;
  t.gemm_tm = t.gemm_tn = 64;  // 16x16 work-items, 16 x (64 + 1 + 64) floats = 8256 bytes
  CHECK(tiled_gemm_misfit(t, gpu(256, 256, 256, 8256)).empty());
  CHECK(tiled_gemm_misfit(t, gpu(255, 256, 256, 32 << 10)).find("256 work-items") !=
        std::string::npos);
  CHECK(tiled_gemm_misfit(t, gpu(1024, 8, 1024, 32 << 10)).find("at most 8x1024x64") !=
        std::string::npos);
  CHECK(tiled_gemm_misfit(t, gpu(1024, 1024, 1024, 8255)).find("8256 bytes of local memory") !=
        std::string::npos);
  t.gemm_wm = 3;
  CHECK(tiled_gemm_misfit(t, gpu(1024, 1024, 1024, 32 << 10)).find("multiples") !=
        std::string::npos);
  t.attn_block_q = 64;
  t.attn_block_k = 64;  // 2 x 64 x 64 floats = 32 KiB
  CHECK(tiled_attention_misfit(t, gpu(1024, 1024, 1024, 32 << 10)).empty());
  CHECK(tiled_attention_misfit(t, gpu(1024, 1024, 1024, 16 << 10)).find("32768 bytes") !=
        std::string::npos);
  CHECK(tiled_attention_misfit(t, gpu(32, 1024, 1024, 32 << 10)).find("64 work-items") !=
        std::string::npos);
}

TEST_CASE("device limits: parameters the device under test cannot take are refused by name") {
  const DeviceInfo& info = test::device()->info();
  {
    // 128x128 work-items a group: more than any OpenCL device allows.
    Graph g(test::device(), test::graph_options());
    Tuning t = g.tuning();
    t.gemm = KernelStyle::Tiled;
    t.gemm_tm = t.gemm_tn = 512;
    g.set_tuning(t);
    const TensorId x = g.input("x", Shape{1, 1, 8, 16});
    const auto w = ops::upload_linear(g, "fc", test::random_vector(16 * 16, 1), {}, 16, 16);
    CHECK_THROWS_WITH_AS(ops::linear(g, "fc", x, w), doctest::Contains("16384 work-items"), Error);
  }
  {
    // Key blocks of 2^16 tokens: 32 MiB of local memory.
    Graph g(test::device(), test::graph_options());
    Tuning t = g.tuning();
    t.attention = KernelStyle::Tiled;
    t.attn_block_q = 8;
    t.attn_block_k = 1 << 16;
    g.set_tuning(t);
    const TensorId qkv = g.input("qkv", Shape{1, 1, 4, 3 * 64});
    if (info.local_mem_bytes < (32u << 20))
      CHECK_THROWS_WITH_AS(ops::attention(g, "attn", qkv),
                           doctest::Contains("bytes of local memory"), Error);
  }
  {
    // A node whose work-group exceeds CL_DEVICE_MAX_WORK_GROUP_SIZE.
    Graph g(test::device(), test::graph_options());
    const TensorId x = g.input("x", Shape{1, 1, 1, 4});
    NodeDesc n;
    n.name = "too_wide";
    n.family = "eltwise";
    n.kernel = "add_gpu";
    n.args = {Arg::in(x), Arg::in(x), Arg::out(x), Arg::integer(4)};
    n.local = {info.max_work_group_size * 2};
    n.global = n.local;
    CHECK_THROWS_WITH_AS(g.add_node(n), doctest::Contains("CL_DEVICE_MAX_WORK_"), Error);
  }
}
