#include "host/image_io.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "host/atomic_file.hpp"
#include "host/error.hpp"
#include "host/npy.hpp"

namespace waft {

namespace {

std::string extension(const std::string& path) {
  std::string e = std::filesystem::path(path).extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return std::tolower(c); });
  return e;
}

// The formats a stereo pair comes in, by their first bytes: PNG, JPEG, TIFF, BMP, PNM (P1-P6)
// and WebP. Anything else never reaches OpenCV, which (as Debian builds it) also hands DICOM
// files to GDCM, which aborts the process on a malformed one, NITF and DTED to GDAL, and decodes
// JPEG 2000, OpenEXR, Radiance HDR and Sun raster.
bool known_image_signature(const unsigned char* b, size_t n) {
  auto starts = [&](const char* sig, size_t len) { return n >= len && !std::memcmp(b, sig, len); };
  return starts("\x89PNG\r\n\x1a\n", 8) || starts("\xff\xd8\xff", 3) || starts("II*\0", 4) ||
         starts("MM\0*", 4) || starts("BM", 2) ||
         (n >= 2 && b[0] == 'P' && b[1] >= '1' && b[1] <= '6') ||
         (starts("RIFF", 4) && n >= 12 && !std::memcmp(b + 8, "WEBP", 4));
}

// At most this many pixels per input image: the float RGB copies take 12 bytes per pixel,
// several times over. (OpenCV's own decoder limit is 2^30 pixels.)
constexpr uint64_t kMaxPixels = uint64_t(1) << 26;

// Width x height as the header of a PNG, JPEG or BMP file states it (0: not found), checked
// before decoding: libjpeg fills in the data a truncated JPEG lacks, and OpenCV's BMP decoder
// the rows a run-length-encoded BMP skips, so a 115-byte JPEG could be decoded to 180 Mpixel.
uint64_t claimed_pixels(const std::vector<unsigned char>& b) {
  auto be16 = [&](size_t i) { return uint64_t(b[i]) << 8 | b[i + 1]; };
  auto le32 = [&](size_t i) {
    return uint32_t(b[i]) | uint32_t(b[i + 1]) << 8 | uint32_t(b[i + 2]) << 16 |
           uint32_t(b[i + 3]) << 24;
  };
  if (b.size() >= 24 && b[0] == 0x89 && b[1] == 'P')  // PNG: IHDR first
    return (be16(16) << 16 | be16(18)) * (be16(20) << 16 | be16(22));
  if (b.size() >= 26 && b[0] == 'B' && b[1] == 'M') {  // BMP: the info header after 14 bytes
    if (le32(14) == 12) return uint64_t(b[18] | b[19] << 8) * uint64_t(b[20] | b[21] << 8);
    const int32_t w = static_cast<int32_t>(le32(18)), h = static_cast<int32_t>(le32(22));
    return uint64_t(std::abs(int64_t(w))) * uint64_t(std::abs(int64_t(h)));
  }
  if (b.size() >= 4 && b[0] == 0xff && b[1] == 0xd8) {  // JPEG: walk the markers to a SOFn
    size_t i = 2;
    while (i + 9 < b.size()) {
      if (b[i] != 0xff) {  // as libjpeg, skip stray bytes to the next marker
        ++i;
        continue;
      }
      const unsigned m = b[i + 1];
      if (m == 0xda) break;  // start of scan: no frame header before it
      if (m == 0xff) {
        ++i;
        continue;
      }
      if (m == 0x01 || (m >= 0xd0 && m <= 0xd8)) {
        i += 2;
        continue;
      }
      if (m >= 0xc0 && m <= 0xcf && m != 0xc4 && m != 0xc8 && m != 0xcc)
        return be16(i + 5) * be16(i + 7);
      i += 2 + be16(i + 2);
    }
  }
  return 0;
}

}  // namespace

void check_image_file(const std::string& path) {
  if (!std::filesystem::exists(path)) throw Error(path + ": no such file");
  {
    std::vector<unsigned char> head(size_t(1) << 20);  // JPEG's SOF may follow 64 KB segments
    std::ifstream in(path, std::ios::binary);
    in.read(reinterpret_cast<char*>(head.data()), std::streamsize(head.size()));
    head.resize(in ? head.size() : size_t(std::max<std::streamsize>(in.gcount(), 0)));
    if (head.empty()) throw Error(path + ": not an image (empty or unreadable)");
    if (!known_image_signature(head.data(), head.size()))
      throw Error(path + ": not an image in a supported format (PNG, JPEG, TIFF, BMP, PNM, WebP)");
    if (const uint64_t px = claimed_pixels(head); px > kMaxPixels)
      throw Error(path + ": the header claims " + std::to_string(px) + " pixels, more than the " +
                  std::to_string(kMaxPixels >> 20) + " Mpixel limit of the input reader");
  }
}

cv::Mat read_image_checked(const std::string& path, int flags) {
  check_image_file(path);
  cv::Mat m;
  try {
    m = cv::imread(path, flags);
  } catch (const cv::Exception& e) {
    throw Error(path + ": cannot decode (" + e.what() + ")");
  }
  if (m.empty()) throw Error(path + ": not an image OpenCV can read");
  if (m.total() > kMaxPixels)
    throw Error(path + ": " + std::to_string(m.cols) + "x" + std::to_string(m.rows) +
                " pixels is more than the " + std::to_string(kMaxPixels >> 20) +
                " Mpixel limit of the input reader");
  return m;
}

RgbImage load_rgb(const std::string& path) {
  check_image_file(path);
  cv::Mat m;
  try {
    m = cv::imread(path, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    throw Error(path + ": cannot decode (" + e.what() + ")");
  }
  if (m.empty()) throw Error(path + ": not an image OpenCV can read");
  if (m.rows < 1 || m.cols < 1) throw Error(path + ": empty image");
  if (m.total() > kMaxPixels)  // formats whose header is not checked above
    throw Error(path + ": " + std::to_string(m.cols) + "x" + std::to_string(m.rows) +
                " pixels is more than the " + std::to_string(kMaxPixels >> 20) +
                " Mpixel limit of the input reader");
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
    write_atomically(path, ".pfm", [&](const std::string& tmp) {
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
    write_atomically(path, ".png", [&](const std::string& tmp) {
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
  write_atomically(path, ext, [&](const std::string& tmp) {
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
  // Check the claimed size against the bytes present before allocating.
  const auto data_at = in.tellg();
  in.seekg(0, std::ios::end);
  const auto end = in.tellg();
  if (data_at < 0 || end < data_at || size_t(end - data_at) / 4 / width < size_t(height))
    throw Error(path + ": truncated PFM");
  in.seekg(data_at);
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
