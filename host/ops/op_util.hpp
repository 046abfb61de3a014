// Small helpers shared by the op launchers.
#pragma once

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

}  // namespace waft::ops
