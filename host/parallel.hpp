// Host threads for load-time weight work (compositions, repacking, transforms): the part of a
// graph build that is not kernels. Per-inference work stays in OpenCL kernels.
#pragma once

#include <functional>
#include <vector>

namespace waft {

// Runs body(i) for i in [0, count) on as many threads as the process may use CPUs (the
// caller's included) and returns when all are done. Calls for different i must not write the
// same data. The first exception a call throws is rethrown here once every thread has stopped;
// the calls not yet started are skipped.
void parallel_for(int count, const std::function<void(int)>& body);

// The threads parallel_for uses at most: the CPUs in the process's affinity mask (a container or
// taskset may allow fewer than the machine has), else the machine's hardware threads.
int parallel_threads();

// The CPUs of the process's affinity mask, ascending; empty when it cannot be read.
std::vector<int> affinity_cpus();

}  // namespace waft
