#define DOCTEST_CONFIG_IMPLEMENT
#include <doctest/doctest.h>

#include "tests/harness.hpp"

int main(int argc, char** argv) {
  doctest::Context context(argc, argv);
  const int rc = context.run();
  // The device's OpenCL objects are released here, before exit(), not by a static destructor
  // (see release_device()).
  waft::test::release_device();
  return rc;
}
