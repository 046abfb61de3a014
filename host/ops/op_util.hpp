// Small helpers shared by the op launchers.
#pragma once

#include <algorithm>
#include <cstddef>
#include <string>

#include "host/graph.hpp"

namespace waft::ops {

enum class Act { None = 0, Gelu = 1, Silu = 2 };  // matches ACT_* in kernels/common.cl

inline size_t round_up(size_t v, size_t m) {
  return (v + m - 1) / m * m;
}
inline int ceil_div(int a, int b) {
  return (a + b - 1) / b;
}

// `preferred` work-items a group, halved until the device's limits take it: for the 1-D kernels
// whose results do not depend on the group size.
inline size_t group_1d(Graph& g, size_t preferred) {
  const DeviceInfo& info = g.device().info();
  size_t n = preferred;
  while (n > 1 && (n > info.max_work_group_size || n > info.max_work_item_sizes[0])) n /= 2;
  return n;
}

// Throws waft::Error("<op> '<name>': <what>") when cond is false.
inline void require(bool cond, const std::string& op, const std::string& name,
                    const std::string& what) {
  if (!cond) throw Error(op + " '" + name + "': " + what);
}

// The tuners' timer: device time of one run of a compiled graph (all its nodes), the fastest of
// min_runs..max_runs runs (the minimum is the least disturbed by other load), running on until
// their sum reaches min_total_ms; it stops after 2 runs when even the fastest is above
// give_up_ms (a candidate clearly slower than the best so far). One untimed run first: PoCL
// compiles the work-group functions at the first launch.
inline double tuner_best_ms(Graph& g, int min_runs, int max_runs, double min_total_ms,
                            double give_up_ms) {
  g.run();
  double best = 1e30, total = 0;
  for (int r = 0; r < max_runs && (r < min_runs || total < min_total_ms); ++r) {
    g.run();
    double ms = 0;
    for (const auto& n : g.node_timings()) ms += n.ms;
    best = std::min(best, ms);
    total += ms;
    if (r >= 1 && best > give_up_ms) break;
  }
  return best;
}

}  // namespace waft::ops
