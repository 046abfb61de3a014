// An environment variable set for a scope: the former value, or its absence, comes back when the
// object goes, an exception included. For the tools and the tests that run the engine under
// another WAFT_* setting (WAFT_KERNELS_DIR, WAFT_CACHE_DIR, WAFT_TUNE: the engine reads them
// when a device opens or a program builds). Not for threads that read the environment meanwhile.
#pragma once

#include <optional>
#include <string>

namespace waft {

class ScopedEnv {
 public:
  // value nullptr: unset for the scope.
  ScopedEnv(std::string name, const char* value);
  ~ScopedEnv();
  ScopedEnv(const ScopedEnv&) = delete;
  ScopedEnv& operator=(const ScopedEnv&) = delete;
  // Sets (or, nullptr, unsets) the variable again within the scope.
  void set(const char* value);

 private:
  std::string name_;
  std::optional<std::string> old_;
};

}  // namespace waft
