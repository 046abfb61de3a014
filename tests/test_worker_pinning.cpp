// PoCL's worker threads (host/device.cpp pocl_worker_pinning): the rule that decides whether the
// engine asks PoCL to pin them (POCL_AFFINITY=1 pins worker i to CPU i), and, on a PoCL device,
// that the workers this process runs are pinned as decided.
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <string>

#include "host/device.hpp"
#include "tests/harness.hpp"

using namespace waft;

TEST_CASE("worker pinning: pinned only where PoCL's CPU i is one the process may use") {
  // The whole machine, numbered from 0: pinned.
  WorkerPinning w = pocl_worker_pinning_rule({0, 1}, 2, nullptr, nullptr, nullptr);
  CHECK(w.pin);
  CHECK(w.reason.find("CPUs 0-1") != std::string::npos);
  CHECK(pocl_worker_pinning_rule({0}, 1, nullptr, nullptr, nullptr).reason.find("CPU 0 ") !=
        std::string::npos);
  CHECK(pocl_worker_pinning_rule({3, 1, 2, 0}, 4, nullptr, nullptr, nullptr).pin);
  // A taskset to some of the CPUs: PoCL still starts one worker per online CPU, and pinning
  // them would move some out of the set.
  w = pocl_worker_pinning_rule({0, 1}, 4, nullptr, nullptr, nullptr);
  CHECK_FALSE(w.pin);
  CHECK(w.reason.find("2 of the 4 online CPUs") != std::string::npos);
  CHECK_FALSE(pocl_worker_pinning_rule({2, 3}, 4, nullptr, nullptr, nullptr).pin);
  // CPUs not numbered from 0 (one offline in the middle): CPU i is not the i-th usable one.
  w = pocl_worker_pinning_rule({0, 2}, 2, nullptr, nullptr, nullptr);
  CHECK_FALSE(w.pin);
  CHECK(w.reason.find("not numbered 0 to 1") != std::string::npos);
  CHECK_FALSE(pocl_worker_pinning_rule({}, 0, nullptr, nullptr, nullptr).pin);
  // The user's POCL_AFFINITY is theirs, whatever it says.
  w = pocl_worker_pinning_rule({0, 1}, 2, "0", nullptr, nullptr);
  CHECK_FALSE(w.pin);
  CHECK(w.reason.find("POCL_AFFINITY=0 set by the user") != std::string::npos);
  CHECK_FALSE(pocl_worker_pinning_rule({0, 1}, 2, "1", nullptr, nullptr).pin);
  // Thread counts PoCL is told: up to the CPUs pins; more, or not a count, does not (worker i
  // past the last CPU cannot be pinned to CPU i).
  CHECK(pocl_worker_pinning_rule({0, 1, 2, 3}, 4, nullptr, "2", nullptr).pin);
  CHECK(pocl_worker_pinning_rule({0, 1, 2, 3}, 4, nullptr, nullptr, "4").pin);
  w = pocl_worker_pinning_rule({0, 1}, 2, nullptr, "3", nullptr);
  CHECK_FALSE(w.pin);
  CHECK(w.reason.find("POCL_MAX_PTHREAD_COUNT=3") != std::string::npos);
  CHECK_FALSE(pocl_worker_pinning_rule({0, 1}, 2, nullptr, nullptr, "8").pin);
  CHECK_FALSE(pocl_worker_pinning_rule({0, 1}, 2, nullptr, "two", nullptr).pin);
  CHECK_FALSE(pocl_worker_pinning_rule({0, 1}, 2, nullptr, "0", nullptr).pin);
}

namespace {

// The CPUs this process's threads may each run on, one entry per thread
// (/proc/self/task/*/status, Cpus_allowed_list).
std::multiset<std::string> thread_cpu_lists() {
  std::multiset<std::string> out;
  for (const auto& task : std::filesystem::directory_iterator("/proc/self/task")) {
    std::ifstream in(task.path() / "status");
    std::string line;
    while (std::getline(in, line))
      if (line.rfind("Cpus_allowed_list:", 0) == 0) {
        std::string v = line.substr(line.find(':') + 1);
        v.erase(0, v.find_first_not_of(" \t"));
        out.insert(v);
      }
  }
  return out;
}

}  // namespace

TEST_CASE("worker pinning: PoCL's workers in this process are pinned as decided") {
  const auto dev = test::device();
  if (!dev->info().is_pocl()) {
    MESSAGE("not a PoCL device: nothing pinned");
    return;
  }
  const WorkerPinning& w = pocl_worker_pinning();
  INFO("decision: ", w.reason);
  const auto lists = thread_cpu_lists();
  if (!w.pin) {
    // Unless the user pinned them (POCL_AFFINITY=1 set by them), no thread of this process is
    // pinned by the engine's doing: nothing to check beyond the decision being stated.
    CHECK_FALSE(w.reason.empty());
    return;
  }
  const char* v = std::getenv("POCL_AFFINITY");
  REQUIRE(v != nullptr);
  CHECK(std::string(v) == "1");
  // One worker on each CPU 0 .. n-1 (PoCL starts them when the device is first listed, before
  // this test's first kernel).
  const unsigned n = dev->info().compute_units;
  for (unsigned c = 0; c < n; ++c)
    CHECK_MESSAGE(lists.count(std::to_string(c)) >= 1, "no thread pinned to CPU ", c);
}
