// Depth and point clouds from a disparity map, as the authors' demo computes them: the official
// K.txt, depth = fx * baseline / disparity with the pixels whose match leaves the right image
// removed, and the back-projected points with depth in (0, z_far].
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "host/atomic_file.hpp"
#include "host/error.hpp"
#include "waft/stereo.hpp"

namespace waft::stereo {

Calibration read_calibration(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error(path + ": no such file (expected K.txt: 9 intrinsics, then the baseline)");
  std::string line1, line2;
  std::getline(in, line1);
  std::getline(in, line2);
  Calibration c;
  std::istringstream a(line1), b(line2);
  int n = 0;
  while (n < 9 && a >> c.K[n]) ++n;
  std::string rest;
  if (n != 9 || (a >> rest))
    throw Error(path + ": line 1 must hold the 9 numbers of the 3x3 intrinsics (row-major)");
  if (!(b >> c.baseline) || (b >> rest))
    throw Error(path + ": line 2 must hold the baseline in metres");
  for (double v : c.K)
    if (!std::isfinite(v)) throw Error(path + ": the intrinsics hold a non-finite number");
  if (!(c.fx() > 0) || !(c.fy() > 0)) throw Error(path + ": fx and fy must be positive");
  if (!(c.baseline > 0) || !std::isfinite(c.baseline))
    throw Error(path + ": the baseline must be positive");
  return c;
}

std::vector<float> disparity_to_depth(int height, int width, const std::vector<float>& disparity,
                                      const Calibration& calib) {
  if (height < 1 || width < 1 || disparity.size() != size_t(height) * width)
    throw Error("disparity_to_depth: " + std::to_string(disparity.size()) +
                " values do not make a " + std::to_string(width) + "x" + std::to_string(height) +
                " map");
  const double fb = calib.fx() * calib.baseline;
  std::vector<float> depth(disparity.size(), 0.f);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const float d = disparity[size_t(y) * width + x];
      if (d > 0 && x - d >= 0) depth[size_t(y) * width + x] = float(fb / d);
    }
  return depth;
}

size_t write_point_cloud(const std::string& path, int height, int width,
                         const std::vector<float>& depth, const std::vector<float>& rgb,
                         const Calibration& calib, double z_far) {
  const size_t n = size_t(height) * width;
  if (height < 1 || width < 1 || depth.size() != n || rgb.size() != n * 3)
    throw Error(path + ": depth and colours do not make a " + std::to_string(width) + "x" +
                std::to_string(height) + " image");
  if (!(z_far > 0)) throw Error("z_far must be positive");
  struct Point {
    float x, y, z;
    uint8_t r, g, b;
  };
  std::vector<Point> pts;
  for (int v = 0; v < height; ++v)
    for (int u = 0; u < width; ++u) {
      const size_t i = size_t(v) * width + u;
      const double z = depth[i];
      if (!(z > 0 && z <= z_far)) continue;
      auto c8 = [&](int k) {
        const float c = rgb[i * 3 + k];
        return uint8_t(std::lround(std::fmin(255.f, std::fmax(0.f, c))));
      };
      pts.push_back({float((u - calib.cx()) * z / calib.fx()),
                     float((v - calib.cy()) * z / calib.fy()), float(z), c8(0), c8(1), c8(2)});
    }
  // Through a temporary file: a failed write leaves nothing behind.
  write_atomically(path, ".ply", [&](const std::string& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    if (!out) throw Error(path + ": cannot write");
    out << "ply\nformat binary_little_endian 1.0\ncomment waft-stereo point cloud\nelement vertex "
        << pts.size()
        << "\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\n"
           "property uchar green\nproperty uchar blue\nend_header\n";
    static_assert(sizeof(float) == 4, "PLY floats are 4 bytes");
    for (const Point& p : pts) {
      // The PLY body is little-endian; so are the machines this builds for (x86, Arm).
      out.write(reinterpret_cast<const char*>(&p.x), 4);
      out.write(reinterpret_cast<const char*>(&p.y), 4);
      out.write(reinterpret_cast<const char*>(&p.z), 4);
      const char c[3] = {char(p.r), char(p.g), char(p.b)};
      out.write(c, 3);
    }
    if (!out) throw Error(path + ": cannot write");
  });
  return pts.size();
}

}  // namespace waft::stereo
