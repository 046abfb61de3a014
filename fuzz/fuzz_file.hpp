// Shared by the file-based fuzz targets: the input written to a private temporary file.
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <string>

inline std::string fuzz_write_file(const uint8_t* data, size_t size, const char* suffix) {
  static const std::string path = "/tmp/waft-fuzz-" + std::to_string(::getpid()) + suffix;
  FILE* f = std::fopen(path.c_str(), "wb");
  if (f) {
    std::fwrite(data, 1, size, f);
    std::fclose(f);
  }
  return path;
}
