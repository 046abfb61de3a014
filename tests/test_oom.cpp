// Out of device memory at allocation: activations larger than the device's largest buffer are
// refused before anything is allocated, and a real allocation failure inside the driver (PoCL,
// host memory capped with RLIMIT_AS for the duration of one call) leaves as a waft::Error naming
// the buffer and the OpenCL status, with the graph still destructible and the device usable.
#include <sys/resource.h>
#include <unistd.h>

#include <cmath>
#include <fstream>
#include <functional>
#include <string>

#include "host/ops/eltwise.hpp"
#include "tests/harness.hpp"

using namespace waft;

namespace {

[[maybe_unused]] bool is_pocl(const Device& d) {
  return d.info().is_pocl();
}

size_t address_space_bytes() {
  std::ifstream f("/proc/self/statm");
  size_t pages = 0;
  f >> pages;
  return pages * size_t(::sysconf(_SC_PAGESIZE));
}

// Runs f with the soft address-space limit `headroom` bytes above what the process maps now;
// restores the limit before returning or throwing.
template <class F>
void with_address_space_headroom(size_t headroom, F&& f) {
  rlimit old{};
  REQUIRE(::getrlimit(RLIMIT_AS, &old) == 0);
  rlimit capped = old;
  capped.rlim_cur = address_space_bytes() + headroom;
  if (old.rlim_cur != RLIM_INFINITY && old.rlim_cur < capped.rlim_cur)
    capped.rlim_cur = old.rlim_cur;
  REQUIRE(::setrlimit(RLIMIT_AS, &capped) == 0);
  try {
    f();
  } catch (...) {
    ::setrlimit(RLIMIT_AS, &old);
    throw;
  }
  ::setrlimit(RLIMIT_AS, &old);
}

// The capped runs need a driver that allocates in this process's address space (PoCL), and
// cannot run under AddressSanitizer, whose allocator aborts on the capped mmap by design.
bool can_cap_driver_memory(const Device& d) {
#if defined(__SANITIZE_ADDRESS__)
  (void)d;
  MESSAGE("skipped under AddressSanitizer (its allocator aborts instead of failing)");
  return false;
#else
  if (!is_pocl(d)) MESSAGE("skipped: the driver (" << d.info().platform_name << ") is not PoCL");
  return is_pocl(d);
#endif
}

// The error `f` throws with the address space capped 64 MiB above its current use.
struct Failure {
  std::string msg;
  int code = 0;
};

Failure fail_under_cap(const std::function<void()>& f) {
  Failure r;
  with_address_space_headroom(size_t(64) << 20, [&] {
    try {
      f();
    } catch (const Error& e) {
      r.msg = e.what();
      r.code = e.cl_code();
    }
  });
  return r;
}

// An OpenCL out-of-memory status, named in the message with what could not be allocated.
void check_out_of_memory(const Failure& f, const std::string& what) {
  MESSAGE(f.msg);
  CHECK(f.msg.find(what) != std::string::npos);
  CHECK((f.msg.find("CL_OUT_OF_HOST_MEMORY") != std::string::npos ||
         f.msg.find("CL_MEM_OBJECT_ALLOCATION_FAILURE") != std::string::npos));
  CHECK(f.code != 0);
}

}  // namespace

TEST_CASE("oom: activations larger than the largest device buffer are refused before allocating") {
  auto dev = test::device();
  const uint64_t max_alloc = dev->info().max_alloc_bytes;
  // One tensor of max_alloc + 1 MiB: [1, 1024, 256, C] floats is C MiB.
  const int c = static_cast<int>(max_alloc >> 20) + 1;
  Graph g(dev);
  const TensorId x = g.input("huge_input", Shape{1, 1024, 256, c});
  g.mark_output(ops::silu(g, "huge_output", x));
  std::string msg;
  try {
    g.compile();
  } catch (const Error& e) {
    msg = e.what();
  }
  MESSAGE(msg);
  CHECK(msg.find("activations need") != std::string::npos);
  CHECK(msg.find("allows buffers of at most " + std::to_string(max_alloc >> 20) + " MiB") !=
        std::string::npos);
  CHECK(msg.find(dev->info().name) != std::string::npos);
}

TEST_CASE("oom: a constant the driver cannot allocate names the constant and the OpenCL status") {
  auto dev = test::device();
  if (!can_cap_driver_memory(*dev)) return;
  const Shape s{1, 1, 1, 128 << 20};  // 512 MiB
  const std::vector<float> data(s.numel(), 0.25f);
  Graph g(dev);
  check_out_of_memory(fail_under_cap([&] { g.constant("huge_weight", s, data); }),
                      "constant 'huge_weight'");
  // With the limit lifted the same call succeeds on the same device.
  Graph again(dev);
  CHECK_NOTHROW(again.constant("huge_weight", s, data));
}

TEST_CASE("oom: an activation arena the driver cannot allocate fails at compile, not at enqueue") {
  auto dev = test::device();
  if (!can_cap_driver_memory(*dev)) return;
  {  // the kernel built beforehand, outside the cap
    Graph warm(dev);
    warm.mark_output(ops::silu(warm, "y", warm.input("x", Shape{1, 4, 4, 4})));
    warm.compile();
  }
  Graph g(dev);
  const TensorId x = g.input("x", Shape{1, 1024, 256, 512});  // 512 MiB
  const TensorId y = ops::silu(g, "y", x);
  g.mark_output(y);
  check_out_of_memory(fail_under_cap([&] { g.compile(); }), "activation arena");
  // The device still works: a small graph on it runs and gives silu(x).
  Graph small(dev);
  const TensorId sx = small.input("x", Shape{1, 2, 2, 4});
  const TensorId sy = ops::silu(small, "y", sx);
  small.mark_output(sy);
  const std::vector<float> in = test::random_vector(16, 3);
  test::run_graph(small, {{sx, in}});
  std::vector<float> want(in.size());
  for (size_t i = 0; i < in.size(); ++i) want[i] = in[i] / (1.f + std::exp(-in[i]));
  test::check_close(small.read(sy), want, 1e-6, 1e-5, "silu after a failed compile");
}
