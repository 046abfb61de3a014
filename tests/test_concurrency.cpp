// Several engines at once: two threads, each running many inferences on the committed tiny-s
// fixture, must give results bitwise identical to the same inferences run one after another on
// one thread. Two arrangements: a graph per thread on one shared model and device (shared
// constant pool, program cache and queue), and a device, model and graph per thread (loaded at
// the same time). Run under the sanitizer build (scripts/test_sanitized.sh), the same cases show
// there is no leak or memory error on the host side.
#include <algorithm>
#include <atomic>
#include <exception>
#include <mutex>
#include <thread>

#include "host/image_io.hpp"
#include "model/waft.hpp"
#include "tests/harness.hpp"

using namespace waft;

namespace {

const std::string kTiny = std::string(WAFT_TEST_DATA) + "/official-tiny-s";
constexpr int kThreads = 2, kRunsPerThread = 6;

struct Pair {
  std::vector<float> left, right;
};

struct Result {
  std::vector<float> disparity, uncertainty;
};

std::shared_ptr<WaftModel> load_tiny(std::shared_ptr<Device> device) {
  LoadOptions lo;
  lo.config_path = kTiny + "/config.yaml";
  return WaftModel::load(std::move(device), kTiny + "/model.pth", lo);
}

// kThreads * kRunsPerThread different stereo pairs: the fixture's 64x96 pair with seeded noise,
// so that every run has its own input and a mix-up between threads would show.
const std::vector<Pair>& pairs(int& height, int& width) {
  static int h = 0, w = 0;
  static const std::vector<Pair> p = [] {
    const RgbImage l = load_rgb(kTiny + "/in_64x96/left.png");
    const RgbImage r = load_rgb(kTiny + "/in_64x96/right.png");
    h = l.height;
    w = l.width;
    std::vector<Pair> v;
    for (int i = 0; i < kThreads * kRunsPerThread; ++i) {
      Pair q{l.data, r.data};
      const auto nl = test::random_vector(q.left.size(), 100 + i, -12.f, 12.f);
      const auto nr = test::random_vector(q.right.size(), 200 + i, -12.f, 12.f);
      for (size_t k = 0; k < q.left.size(); ++k) {
        q.left[k] = std::clamp(q.left[k] + nl[k], 0.f, 255.f);
        q.right[k] = std::clamp(q.right[k] + nr[k], 0.f, 255.f);
      }
      v.push_back(std::move(q));
    }
    return v;
  }();
  height = h;
  width = w;
  return p;
}

Result run_one(WaftGraph& g, const Pair& p) {
  const WaftOutputs o = g.run(p.left, p.right);
  return {o.disparity, o.uncertainty};
}

// The references: every pair in order, one graph, one thread.
const std::vector<Result>& sequential() {
  static const std::vector<Result> r = [] {
    int h, w;
    const auto& in = pairs(h, w);
    auto model = load_tiny(test::device());
    WaftGraph g(*model, h, w);
    std::vector<Result> v;
    for (const Pair& p : in) v.push_back(run_one(g, p));
    return v;
  }();
  return r;
}

// Runs body(thread index) on kThreads threads started together; rethrows the first failure.
template <class F>
void on_threads(F body) {
  std::atomic<int> ready{0};
  std::exception_ptr failure;
  std::mutex m;
  std::vector<std::thread> ts;
  for (int t = 0; t < kThreads; ++t)
    ts.emplace_back([&, t] {
      ++ready;
      while (ready < kThreads) std::this_thread::yield();
      try {
        body(t);
      } catch (...) {
        std::lock_guard<std::mutex> lock(m);
        if (!failure) failure = std::current_exception();
      }
    });
  for (auto& th : ts) th.join();
  if (failure) std::rethrow_exception(failure);
}

// Thread t runs pairs t, t + kThreads, ... so the two threads alternate over the inputs.
void check_threads(const std::vector<std::vector<Result>>& got) {
  const auto& ref = sequential();
  int compared = 0;
  for (int t = 0; t < kThreads; ++t) {
    REQUIRE(got[t].size() == size_t(kRunsPerThread));
    for (int i = 0; i < kRunsPerThread; ++i) {
      const size_t k = size_t(i) * kThreads + t;
      CHECK_MESSAGE(got[t][i].disparity == ref[k].disparity,
                    "thread " << t << ", run " << i << " (pair " << k << "): disparity differs");
      CHECK_MESSAGE(got[t][i].uncertainty == ref[k].uncertainty,
                    "thread " << t << ", run " << i << " (pair " << k << "): uncertainty differs");
      ++compared;
    }
  }
  CHECK(compared == kThreads * kRunsPerThread);
}

}  // namespace

TEST_CASE("concurrency: the references differ from pair to pair") {
  // Otherwise a thread reading another thread's result would go unnoticed.
  const auto& ref = sequential();
  REQUIRE(ref.size() == size_t(kThreads * kRunsPerThread));
  for (size_t k = 1; k < ref.size(); ++k) CHECK(ref[k].disparity != ref[0].disparity);
}

TEST_CASE("concurrency: one model and device, a graph per thread, equal sequential runs") {
  int h, w;
  const auto& in = pairs(h, w);
  sequential();
  auto model = load_tiny(test::device());
  std::vector<std::vector<Result>> got(kThreads);
  on_threads([&](int t) {
    WaftGraph g(*model, h, w);  // both graphs are built at the same time, from one pool
    for (int i = 0; i < kRunsPerThread; ++i)
      got[t].push_back(run_one(g, in[size_t(i) * kThreads + t]));
  });
  check_threads(got);
}

TEST_CASE("concurrency: a device, model and graph per thread, equal sequential runs") {
  int h, w;
  const auto& in = pairs(h, w);
  sequential();
  std::vector<std::vector<Result>> got(kThreads);
  on_threads([&](int t) {
    auto device = Device::open();  // its own context, queue and program cache
    auto model = load_tiny(device);
    WaftGraph g(*model, h, w);
    for (int i = 0; i < kRunsPerThread; ++i)
      got[t].push_back(run_one(g, in[size_t(i) * kThreads + t]));
  });
  check_threads(got);
}
