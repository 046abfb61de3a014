#include "host/parallel.hpp"

#include <sched.h>

#include <algorithm>
#include <atomic>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace waft {

namespace {

int usable_cpus() {
  const int n = static_cast<int>(affinity_cpus().size());
  if (n > 0) return n;
  return std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
}

}  // namespace

std::vector<int> affinity_cpus() {
  std::vector<int> cpus;
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof set, &set) == 0)
    for (int c = 0; c < CPU_SETSIZE; ++c)
      if (CPU_ISSET(c, &set)) cpus.push_back(c);
  return cpus;
}

int parallel_threads() {
  static const int cpus = usable_cpus();
  return cpus;
}

void parallel_for(int count, const std::function<void(int)>& body) {
  if (count <= 0) return;
  const int threads = std::min(count, parallel_threads());
  std::atomic<int> next{0};
  std::atomic<bool> failed{false};
  std::exception_ptr first_error;
  std::mutex error_mutex;
  auto work = [&] {
    for (int i = next++; i < count && !failed; i = next++) {
      try {
        body(i);
      } catch (...) {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (!first_error) first_error = std::current_exception();
        failed = true;
      }
    }
  };
  // Joins every helper started, on every way out of this function: the helpers refer to its
  // locals.
  struct Helpers {
    std::vector<std::thread> threads;
    ~Helpers() {
      for (std::thread& t : threads) t.join();
    }
  } helpers;
  try {
    helpers.threads.reserve(size_t(threads - 1));
    for (int t = 1; t < threads; ++t) helpers.threads.emplace_back(work);
  } catch (...) {
    // No more threads to be had (std::system_error, std::bad_alloc): the ones started and this
    // one do the work.
  }
  work();
  for (std::thread& t : helpers.threads) t.join();
  helpers.threads.clear();
  if (first_error) std::rethrow_exception(first_error);
}

}  // namespace waft
