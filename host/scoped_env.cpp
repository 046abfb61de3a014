#include "host/scoped_env.hpp"

#include <cstdlib>

namespace waft {

ScopedEnv::ScopedEnv(std::string name, const char* value) : name_(std::move(name)) {
  if (const char* old = std::getenv(name_.c_str())) old_ = old;
  set(value);
}

ScopedEnv::~ScopedEnv() {
  set(old_ ? old_->c_str() : nullptr);
}

void ScopedEnv::set(const char* value) {
  if (value)
    ::setenv(name_.c_str(), value, 1);
  else
    ::unsetenv(name_.c_str());
}

}  // namespace waft
