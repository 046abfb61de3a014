#include "host/image_io.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "host/error.hpp"
#include "host/npy.hpp"

namespace waft {

namespace {

std::string extension(const std::string& path) {
  std::string e = std::filesystem::path(path).extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return std::tolower(c); });
  return e;
}

// Writes through `write(tmp)` and renames; removes the temporary file on failure.
template <class F>
void atomic_write(const std::string& path, const std::string& ext, F&& write) {
  const std::string tmp = path + ".tmp" + ext;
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

}  // namespace

RgbImage load_rgb(const std::string& path) {
  if (!std::filesystem::exists(path)) throw Error(path + ": no such file");
  cv::Mat m;
  try {
    m = cv::imread(path, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    throw Error(path + ": cannot decode (" + e.what() + ")");
  }
  if (m.empty()) throw Error(path + ": not an image OpenCV can read");
  if (m.rows < 1 || m.cols < 1) throw Error(path + ": empty image");
  RgbImage img;
  if (m.depth() == CV_16U) {
    img.notices.push_back(path + ": 16-bit image scaled to 8-bit range (value / 257)");
    m.convertTo(m, CV_32F, 1.0 / 257.0);
  } else if (m.depth() == CV_8U) {
    m.convertTo(m, CV_32F);
  } else {
    throw Error(path + ": unsupported pixel depth (expected 8- or 16-bit)");
  }
  cv::Mat rgb;
  if (m.channels() == 1) {
    img.notices.push_back(path + ": grayscale image replicated to RGB");
    cv::cvtColor(m, rgb, cv::COLOR_GRAY2RGB);
  } else if (m.channels() == 3) {
    cv::cvtColor(m, rgb, cv::COLOR_BGR2RGB);
  } else if (m.channels() == 4) {
    img.notices.push_back(path + ": alpha channel dropped");
    cv::cvtColor(m, rgb, cv::COLOR_BGRA2RGB);
  } else {
    throw Error(path + ": " + std::to_string(m.channels()) + " channels (expected 1, 3 or 4)");
  }
  img.height = rgb.rows;
  img.width = rgb.cols;
  img.data.resize(size_t(img.height) * img.width * 3);
  for (int y = 0; y < img.height; ++y)
    std::memcpy(img.data.data() + size_t(y) * img.width * 3, rgb.ptr<float>(y),
                size_t(img.width) * 3 * sizeof(float));
  return img;
}

void write_disparity(const std::string& path, int height, int width, const std::vector<float>& d) {
  if (d.size() != size_t(height) * width) throw Error(path + ": disparity size mismatch");
  const std::string ext = extension(path);
  if (ext == ".npy") {
    write_npy(path, {height, width}, d);
  } else if (ext == ".pfm") {
    atomic_write(path, ".pfm", [&](const std::string& tmp) {
      std::ofstream out(tmp, std::ios::binary);
      out << "Pf\n" << width << " " << height << "\n-1\n";
      for (int y = height - 1; y >= 0; --y)
        out.write(reinterpret_cast<const char*>(d.data() + size_t(y) * width),
                  std::streamsize(width * sizeof(float)));
      if (!out) throw Error(path + ": write failed");
    });
  } else if (ext == ".png") {
    cv::Mat m(height, width, CV_16U);
    for (int y = 0; y < height; ++y)
      for (int x = 0; x < width; ++x) {
        const float v = d[size_t(y) * width + x];
        m.at<uint16_t>(y, x) = static_cast<uint16_t>(
            std::isfinite(v) ? std::clamp(std::nearbyint(v * 256.f), 0.f, 65535.f) : 0.f);
      }
    atomic_write(path, ".png", [&](const std::string& tmp) {
      if (!cv::imwrite(tmp, m)) throw Error(path + ": cannot write PNG");
    });
  } else {
    throw Error(path + ": unknown output format '" + ext + "' (use .npy, .pfm or .png)");
  }
}

std::pair<float, float> write_colormap(const std::string& path, int height, int width,
                                       const std::vector<float>& v, float lo, float hi) {
  if (v.size() != size_t(height) * width) throw Error(path + ": map size mismatch");
  if (!(lo < hi)) {
    lo = INFINITY;
    hi = -INFINITY;
    for (float x : v)
      if (std::isfinite(x)) {
        lo = std::min(lo, x);
        hi = std::max(hi, x);
      }
    if (!(lo < hi)) hi = lo + 1;
  }
  cv::Mat gray(height, width, CV_8U);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const float t = v[size_t(y) * width + x];
      const float u = std::isfinite(t) ? (t - lo) / (hi - lo) * 255.f : 0.f;
      gray.at<uint8_t>(y, x) = static_cast<uint8_t>(std::clamp(u, 0.f, 255.f) + 0.5f);
    }
  cv::Mat color;
  cv::applyColorMap(gray, color, cv::COLORMAP_TURBO);
  const std::string ext = extension(path);
  atomic_write(path, ext, [&](const std::string& tmp) {
    bool ok = false;
    try {
      ok = cv::imwrite(tmp, color);
    } catch (const cv::Exception&) {
      ok = false;
    }
    if (!ok) throw Error(path + ": cannot write an image with extension '" + ext + "'");
  });
  return {lo, hi};
}

std::vector<float> read_pfm(const std::string& path, int& height, int& width) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path + ": cannot open");
  std::string magic;
  double scale = 0;
  in >> magic >> width >> height >> scale;
  in.get();
  if (magic != "Pf" || width <= 0 || height <= 0 || width > (1 << 16) || height > (1 << 16))
    throw Error(path + ": not a one-channel PFM");
  std::vector<float> d(size_t(height) * width);
  for (int y = height - 1; y >= 0; --y)
    in.read(reinterpret_cast<char*>(d.data() + size_t(y) * width), std::streamsize(width * 4));
  if (!in) throw Error(path + ": truncated PFM");
  if (scale > 0) {  // big-endian
    for (float& v : d) {
      uint32_t u;
      std::memcpy(&u, &v, 4);
      u = __builtin_bswap32(u);
      std::memcpy(&v, &u, 4);
    }
  }
  return d;
}

}  // namespace waft
