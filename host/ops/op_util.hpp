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

// Throws waft::Error("<op> '<name>': <what>") when cond is false.
inline void require(bool cond, const std::string& op, const std::string& name,
                    const std::string& what) {
  if (!cond) throw Error(op + " '" + name + "': " + what);
}

}  // namespace waft::ops
