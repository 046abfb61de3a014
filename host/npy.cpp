#include "host/npy.hpp"

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "host/atomic_file.hpp"
#include "host/error.hpp"

namespace waft {

NpyArray read_npy(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path + ": cannot open");
  char magic[8];
  if (!in.read(magic, 8) || std::memcmp(magic, "\x93NUMPY", 6) != 0)
    throw Error(path + ": not a .npy file");
  uint32_t hlen = 0;
  if (magic[6] == 1) {
    unsigned char b[2];
    in.read(reinterpret_cast<char*>(b), 2);
    hlen = b[0] | (b[1] << 8);
  } else {
    unsigned char b[4];
    in.read(reinterpret_cast<char*>(b), 4);
    hlen = b[0] | (b[1] << 8) | (b[2] << 16) | (uint32_t(b[3]) << 24);
  }
  if (!in || hlen > (1u << 20)) throw Error(path + ": bad .npy header");
  std::string h(hlen, '\0');
  if (!in.read(h.data(), hlen)) throw Error(path + ": bad .npy header");
  NpyArray a;
  auto field = [&](const std::string& key) {
    const auto k = h.find("'" + key + "'");
    const auto colon = k == std::string::npos ? k : h.find(':', k);
    if (colon == std::string::npos) throw Error(path + ": .npy header lacks '" + key + "'");
    return h.substr(colon + 1);
  };
  const std::string descr = field("descr");
  const auto q1 = descr.find('\'');
  const auto q2 = q1 == std::string::npos ? q1 : descr.find('\'', q1 + 1);
  if (q2 == std::string::npos) throw Error(path + ": bad .npy dtype");
  a.dtype = descr.substr(q1 + 1, q2 - q1 - 1);
  if (a.dtype != "<f4" && a.dtype != "<f8") throw Error(path + ": unsupported dtype " + a.dtype);
  if (field("fortran_order").find("False") > 2) throw Error(path + ": Fortran order unsupported");
  std::string shape = field("shape");
  const auto open = shape.find('('), close = shape.find(')');
  if (open == std::string::npos || close == std::string::npos || close < open)
    throw Error(path + ": bad .npy shape");
  shape = shape.substr(open + 1, close - open - 1);
  // The element count is bounded by the bytes the file holds (no allocation beyond it).
  in.seekg(0, std::ios::end);
  const auto end = in.tellg();
  in.seekg(std::streamoff(10 + (magic[6] == 1 ? 0 : 2)) + hlen, std::ios::beg);
  const size_t bytes = end > in.tellg() ? size_t(end - in.tellg()) : 0;
  const size_t esize = a.dtype == "<f4" ? 4 : 8;
  size_t n = 1;
  for (size_t p = 0; p < shape.size();) {
    const auto c = shape.find(',', p);
    const std::string tok = shape.substr(p, c == std::string::npos ? std::string::npos : c - p);
    const auto d0 = tok.find_first_not_of(" "), d1 = tok.find_last_not_of(" ");
    if (d0 != std::string::npos) {
      const std::string num = tok.substr(d0, d1 - d0 + 1);
      if (num.size() > 12 || num.find_first_not_of("0123456789") != std::string::npos)
        throw Error(path + ": bad .npy shape");
      a.shape.push_back(std::stoll(num));
      const size_t dim = size_t(a.shape.back());
      if (dim != 0 && n > bytes / esize / dim) throw Error(path + ": truncated .npy data");
      n *= dim;
    }
    if (c == std::string::npos) break;
    p = c + 1;
  }
  a.data.resize(n);
  if (a.dtype == "<f4") {
    in.read(reinterpret_cast<char*>(a.data.data()), std::streamsize(n * 4));
  } else {
    std::vector<double> d(n);
    in.read(reinterpret_cast<char*>(d.data()), std::streamsize(n * 8));
    for (size_t i = 0; i < n; ++i) a.data[i] = static_cast<float>(d[i]);
  }
  if (!in) throw Error(path + ": truncated .npy data");
  return a;
}

void write_npy(const std::string& path, const std::vector<int64_t>& shape,
               const std::vector<float>& data) {
  std::string s = "(";
  for (size_t i = 0; i < shape.size(); ++i)
    s += std::to_string(shape[i]) + (shape.size() == 1 || i + 1 < shape.size() ? "," : "");
  s += ")";
  std::string h = "{'descr': '<f4', 'fortran_order': False, 'shape': " + s + ", }";
  while ((10 + h.size() + 1) % 64) h += ' ';
  h += '\n';
  write_atomically(path, "", [&](const std::string& tmp) {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw Error(path + ": cannot write");
    out.write("\x93NUMPY\x01\x00", 8);
    const uint16_t len = static_cast<uint16_t>(h.size());
    out.put(static_cast<char>(len & 0xff));
    out.put(static_cast<char>(len >> 8));
    out << h;
    out.write(reinterpret_cast<const char*>(data.data()), std::streamsize(data.size() * 4));
    if (!out) throw Error(path + ": write failed");
  });
}

}  // namespace waft
