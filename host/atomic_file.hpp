// Output files that appear whole or not at all: the content goes to a temporary file beside the
// target, renamed into place when complete; on any failure the temporary is removed and nothing
// is left at the target (no partial output after a failed run).
#pragma once

#include <cstdio>
#include <filesystem>
#include <string>

#include "host/error.hpp"

namespace waft {

// Calls write(tmp) with tmp = path + ".tmp" + suffix (a suffix keeps the extension for writers
// that choose the format by it), then renames tmp to path. Exceptions from write propagate after
// the temporary is removed; a failed rename throws waft::Error naming path.
template <class F>
void write_atomically(const std::string& path, const std::string& suffix, F&& write) {
  const std::string tmp = path + ".tmp" + suffix;
  try {
    write(tmp);
  } catch (...) {
    std::remove(tmp.c_str());
    throw;
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::remove(tmp.c_str());
    throw Error(path + ": cannot write (" + ec.message() + ")");
  }
}

}  // namespace waft
