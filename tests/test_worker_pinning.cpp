// PoCL's worker threads (host/device.cpp pocl_worker_pinning): the rule that decides whether the
// engine asks PoCL to pin them (POCL_AFFINITY=1 pins worker i to CPU i), and, on a PoCL device,
// that the workers this process runs are pinned as decided.
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "host/device.hpp"
#include "tests/harness.hpp"

using namespace waft;

namespace {

// The rule with no thread count set, or with one.
WorkerPinning rule(const std::vector<int>& allowed, int online, const char* affinity = nullptr,
                   const char* name = nullptr, const char* value = nullptr) {
  std::vector<std::pair<std::string, const char*>> counts;
  for (const char* v : kPoclThreadCountVariables)
    counts.emplace_back(v, name && std::string(name) == v ? value : nullptr);
  return pocl_worker_pinning_rule(allowed, online, affinity, counts);
}

}  // namespace

TEST_CASE("worker pinning: pinned only where PoCL's CPU i is one the process may use") {
  // The whole machine, numbered from 0: pinned.
  WorkerPinning w = rule({0, 1}, 2);
  CHECK(w.pin);
  CHECK(w.reason.find("CPUs 0-1") != std::string::npos);
  CHECK(rule({0}, 1).reason.find("CPU 0 ") != std::string::npos);
  CHECK(rule({3, 1, 2, 0}, 4).pin);
  // A taskset to some of the CPUs: PoCL still starts one worker per online CPU, and pinning
  // them would move some out of the set.
  w = rule({0, 1}, 4);
  CHECK_FALSE(w.pin);
  CHECK(w.reason.find("2 of the 4 online CPUs") != std::string::npos);
  CHECK_FALSE(rule({2, 3}, 4).pin);
  // CPUs not numbered from 0 (one offline in the middle): CPU i is not the i-th usable one.
  w = rule({0, 2}, 2);
  CHECK_FALSE(w.pin);
  CHECK(w.reason.find("not numbered 0 to 1") != std::string::npos);
  // Nothing known (sched_getaffinity or sysconf failed).
  CHECK(rule({}, 2).reason.find("could not be read") != std::string::npos);
  CHECK_FALSE(rule({0, 1}, -1).pin);
  // The user's POCL_AFFINITY is theirs, whatever it says.
  w = rule({0, 1}, 2, "0");
  CHECK_FALSE(w.pin);
  CHECK(w.reason.find("POCL_AFFINITY=0 set by the user") != std::string::npos);
  CHECK_FALSE(rule({0, 1}, 2, "1").pin);
  // Thread counts PoCL is told, under each of its versions' names: up to the CPUs pins; more,
  // or not a count, does not (PoCL aborts where it cannot pin worker i to CPU i).
  for (const char* name : kPoclThreadCountVariables) {
    CAPTURE(name);
    CHECK(rule({0, 1, 2, 3}, 4, nullptr, name, "2").pin);
    CHECK(rule({0, 1, 2, 3}, 4, nullptr, name, "4").pin);
    w = rule({0, 1}, 2, nullptr, name, "3");
    CHECK_FALSE(w.pin);
    CHECK(w.reason.find(std::string(name) + "=3") != std::string::npos);
    CHECK_FALSE(rule({0, 1}, 2, nullptr, name, "two").pin);
    CHECK_FALSE(rule({0, 1}, 2, nullptr, name, "0").pin);
    CHECK_FALSE(rule({0, 1}, 2, nullptr, name, "2 ").pin);
  }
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
  if (!dev->info().is_pocl() || !dev->is_cpu()) {
    MESSAGE("not PoCL's CPU device: nothing pinned");
    return;
  }
  const WorkerPinning& w = pocl_worker_pinning();
  INFO("decision: ", w.reason);
  const char* v = std::getenv("POCL_AFFINITY");
  if (!w.pin) {
    // The variable is the user's, as they left it, or absent: the engine set nothing.
    if (w.reason.find("set by the user") != std::string::npos) {
      REQUIRE(v != nullptr);
      CHECK(w.reason.find(std::string("POCL_AFFINITY=") + v + " ") != std::string::npos);
    } else {
      CHECK(v == nullptr);
    }
    return;
  }
  // Set for PoCL's start only: gone again, so that child processes decide for themselves.
  CHECK(v == nullptr);
  const unsigned n = dev->info().compute_units;
  if (n < 2) {
    MESSAGE("one CPU: a pinned worker looks like any other thread");
    return;
  }
  // With two CPUs or more no thread has a single CPU unless pinned: one on each of 0 .. n-1
  // (PoCL started them when the device was first listed, before the variable went).
  const auto lists = thread_cpu_lists();
  for (unsigned c = 0; c < n; ++c)
    CHECK_MESSAGE(lists.count(std::to_string(c)) >= 1, "no thread pinned to CPU ", c);
}
