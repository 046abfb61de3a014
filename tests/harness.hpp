// Shared helpers of the kernel tests: the device under test, seeded random data, and a
// comparison that reports the largest error seen against the CPU reference.
#pragma once

#include <doctest/doctest.h>

#include <memory>
#include <string>
#include <vector>

#include "host/device.hpp"
#include "host/graph.hpp"

namespace waft::test {

// The device the suite runs on: WAFT_DEVICE, else the default choice. Opened once per process.
std::shared_ptr<Device> device();

// n values uniform in [lo, hi), deterministic in seed.
std::vector<float> random_vector(size_t n, unsigned seed, float lo = -1.f, float hi = 1.f);

struct Diff {
  double max_abs = 0;  // max |got - want|
  double max_rel = 0;  // max |got - want| / max(|want|, 1)
  size_t worst = 0;    // index of the worst element (by the tolerance ratio)
  bool ok = true;
};

// Element-wise |got - want| <= atol + rtol * |want|. Prints the largest error under `label`
// (and appends it to the file named by WAFT_ERROR_REPORT, for the issue notes), and CHECKs.
Diff check_close(const std::vector<float>& got, const std::vector<float>& want, double atol,
                 double rtol, const std::string& label);

// Builds and runs a graph whose inputs are filled from `inputs` (in the order they were declared).
void run_graph(Graph& g, const std::vector<std::pair<TensorId, std::vector<float>>>& inputs);

}  // namespace waft::test
