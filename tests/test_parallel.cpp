// host/parallel.cpp: the load-time thread helper runs every index once, and a failure in any
// call reaches the caller (after every thread has stopped) instead of terminating the process.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <vector>

#include "host/parallel.hpp"
#include "tests/harness.hpp"

using namespace waft;

TEST_CASE("parallel_for: every index exactly once, none for an empty range") {
  for (int count : {0, 1, 2, 3, 17, 1000}) {
    std::vector<std::atomic<int>> calls(size_t(count > 0 ? count : 1));
    for (auto& c : calls) c = 0;
    parallel_for(count, [&](int i) { ++calls[size_t(i)]; });
    for (int i = 0; i < count; ++i)
      CHECK_MESSAGE(calls[size_t(i)] == 1, "index ", i, " of ", count);
    if (count == 0) CHECK(calls[0] == 0);
  }
  parallel_for(-3, [](int) { FAIL("called for a negative count"); });
}

TEST_CASE("parallel_for: the work is spread over the machine's threads") {
  if (parallel_threads() < 2) {
    MESSAGE("one usable CPU: nothing to spread over");
    return;
  }
  // Every call waits (up to 10 s) until a second thread has taken part, so with one thread
  // doing all the work the test fails rather than passing by luck of timing.
  std::mutex m;
  std::vector<std::thread::id> seen;
  std::atomic<int> distinct{0};
  parallel_for(8, [&](int) {
    {
      std::lock_guard<std::mutex> lock(m);
      if (std::find(seen.begin(), seen.end(), std::this_thread::get_id()) == seen.end()) {
        seen.push_back(std::this_thread::get_id());
        ++distinct;
      }
    }
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (distinct < 2 && std::chrono::steady_clock::now() < until)
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
  });
  CHECK(distinct >= 2);
}

TEST_CASE("parallel_for: the first exception is rethrown to the caller, later calls skipped") {
  // 0.1 ms a call: 2,000 calls take 0.1 s or more on two threads if nothing stopped them.
  std::atomic<int> done{0};
  CHECK_THROWS_WITH_AS(parallel_for(2000,
                                    [&](int i) {
                                      if (i == 5) throw std::runtime_error("index 5 failed");
                                      std::this_thread::sleep_for(std::chrono::microseconds(100));
                                      ++done;
                                    }),
                       "index 5 failed", std::runtime_error);
  CHECK(done < 1000);
}
