#include "host/kernel_source.hpp"

#include <cstdlib>
#include <fstream>
#include <sstream>

#include "host/error.hpp"

namespace waft {

namespace {

std::string raw_source(const std::string& family) {
  if (const char* dir = std::getenv("WAFT_KERNELS_DIR"); dir && *dir) {
    const std::string path = std::string(dir) + "/" + family + ".cl";
    std::ifstream in(path, std::ios::binary);
    if (!in) throw Error("WAFT_KERNELS_DIR is set but cannot read kernel file " + path);
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
  }
  for (const auto& k : embedded_kernels())
    if (family == k.family) return k.source;
  throw Error("no embedded kernel family '" + family + "' (kernels/" + family + ".cl)");
}

}  // namespace

std::string kernel_source(const std::string& family) {
  if (family == "common") return raw_source("common");
  // #line resets keep build-log line numbers pointing into the family's own file.
  return raw_source("common") + "\n#line 1\n" + raw_source(family);
}

}  // namespace waft
