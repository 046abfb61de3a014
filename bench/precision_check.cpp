// waft-bench-precision: how far half storage (--precision f16) moves the disparity from float
// storage, on one pair, for any architecture (seeded random weights) or checkpoint: the check
// for networks the committed fixtures do not cover (DAv2S-4-sized and larger). Float storage is
// the reference here because its parity with the official float64 code is proven by the tests
// (tests/test_model.cpp); the figures go to bench/RESULTS.md.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "waft/stereo.hpp"

using namespace waft::stereo;

namespace {

const char* kUsage = R"(waft-bench-precision: f16 against f32 storage on one stereo pair

Usage:
  waft-bench-precision (--arch dav2s-4|dav2b-4|dav2l-5 | --weights MODEL [--config CFG])
                       --left L.png --right R.png [--size HxW] [--device SPEC] [--json FILE]

  --arch NAME     an official architecture with seeded random weights
  --weights FILE  a checkpoint (.pth or .safetensors), with --config its YAML
  --left/--right  the pair (resized to --size with INTER_AREA when given)
  --device SPEC   device index or name substring (default: WAFT_DEVICE, first GPU, first CPU)
  --json FILE     also write the figures as JSON

Prints, per iteration and for the final disparity, the largest and the mean absolute difference
between the two storages (pixels), the share of pixels that differ by more than 0.5 and 1 px,
and each run's latency.
)";

struct Diff {
  double max_abs = 0, mean_abs = 0, over_half = 0, over_one = 0, ref_max = 0;
};

Diff diff(const std::vector<float>& a, const std::vector<float>& ref) {
  Diff d;
  if (ref.empty() || a.size() != ref.size()) return d;
  for (size_t i = 0; i < a.size(); ++i) {
    const double e = std::fabs(double(a[i]) - ref[i]);
    d.max_abs = std::max(d.max_abs, std::isnan(e) ? INFINITY : e);
    d.mean_abs += e;
    d.over_half += e > 0.5;
    d.over_one += e > 1.0;
    d.ref_max = std::max(d.ref_max, std::fabs(double(ref[i])));
  }
  d.mean_abs /= double(a.size());
  d.over_half /= double(a.size());
  d.over_one /= double(a.size());
  return d;
}

Image resized(const Image& im, int h, int w) {
  if (h == 0 || (im.height == h && im.width == w)) return im;
  cv::Mat src(im.height, im.width, CV_32FC3, const_cast<float*>(im.rgb.data())), dst;
  cv::resize(src, dst, cv::Size(w, h), 0, 0, cv::INTER_AREA);
  Image out;
  out.height = h;
  out.width = w;
  out.rgb.assign(dst.ptr<float>(), dst.ptr<float>() + size_t(h) * w * 3);
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    std::string arch, weights, config, left_path, right_path, device, json_path;
    int H = 0, W = 0;
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      auto value = [&]() -> std::string {
        if (i + 1 >= argc) throw waft::Error(a + " needs a value");
        return argv[++i];
      };
      if (a == "--help" || a == "-h") {
        std::fputs(kUsage, stdout);
        return 0;
      } else if (a == "--arch")
        arch = value();
      else if (a == "--weights")
        weights = value();
      else if (a == "--config")
        config = value();
      else if (a == "--left")
        left_path = value();
      else if (a == "--right")
        right_path = value();
      else if (a == "--device")
        device = value();
      else if (a == "--json")
        json_path = value();
      else if (a == "--size") {
        const std::string v = value();
        const auto x = v.find('x');
        char *e1 = nullptr, *e2 = nullptr;
        const std::string hs = x == std::string::npos ? "" : v.substr(0, x);
        const std::string ws = x == std::string::npos ? "" : v.substr(x + 1);
        H = int(std::strtol(hs.c_str(), &e1, 10));
        W = int(std::strtol(ws.c_str(), &e2, 10));
        if (hs.empty() || ws.empty() || *e1 || *e2 || H < 1 || W < 1)
          throw waft::Error("--size expects HxW, e.g. 544x960, got '" + v + "'");
      } else
        throw waft::Error("unknown option '" + a + "' (see waft-bench-precision --help)");
    }
    if (arch.empty() == weights.empty())
      throw waft::Error("give exactly one of --arch and --weights");
    if (left_path.empty() || right_path.empty())
      throw waft::Error("--left and --right are required");
    ModelOptions mo;
    mo.config = config;
    const Model model =
        arch.empty() ? Model::load(weights, mo) : Model::official_architecture(arch);
    const Image left = resized(load_image(left_path), H, W);
    const Image right = resized(load_image(right_path), H, W);
    std::printf("model: %s, pair %dx%d (H x W)\n",
                model.name().empty() ? "custom" : model.name().c_str(), left.height, left.width);
    Result res[2];
    double ms[2] = {0, 0};
    const Precision precisions[2] = {Precision::F32, Precision::F16};
    std::string device_name;
    for (int k = 0; k < 2; ++k) {
      EngineOptions eo;
      eo.device = device;
      eo.precision = precisions[k];
      Engine engine(model, eo);
      device_name = engine.device().name;
      engine.prepare(left.height, left.width);
      engine.run(left, right);  // first launches compile work-group functions on PoCL
      res[k] = engine.run(left, right);
      ms[k] = res[k].latency_ms;
      std::printf("%s: %.1f ms on %s\n", precision_name(precisions[k]), ms[k], device_name.c_str());
    }
    nlohmann::json j;
    j["device"] = device_name;
    j["model"] = model.name().empty() ? "custom" : model.name();
    j["size"] = {left.height, left.width};
    j["latency_ms"] = {{"f32", ms[0]}, {"f16", ms[1]}};
    auto report = [&](const std::string& what, const std::vector<float>& f16,
                      const std::vector<float>& f32) {
      const Diff d = diff(f16, f32);
      std::printf(
          "%-12s max |f16 - f32| %.4f px, mean %.5f px, >0.5 px %.3f %%, >1 px %.3f %% "
          "(max |f32| %.1f px)\n",
          what.c_str(), d.max_abs, d.mean_abs, 100 * d.over_half, 100 * d.over_one, d.ref_max);
      j["diff"][what] = {{"max_abs", d.max_abs},
                         {"mean_abs", d.mean_abs},
                         {"frac_over_0_5", d.over_half},
                         {"frac_over_1", d.over_one},
                         {"ref_max_abs", d.ref_max}};
    };
    for (size_t t = 0; t < res[0].iterations.size() && t < res[1].iterations.size(); ++t)
      report("iteration " + std::to_string(t + 1), res[1].iterations[t], res[0].iterations[t]);
    report("disparity", res[1].disparity, res[0].disparity);
    if (!json_path.empty()) {
      std::ofstream out(json_path);
      out << j.dump(2) << "\n";
      if (!out) throw waft::Error(json_path + ": cannot write");
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "waft-bench-precision: %s\n", e.what());
    return 1;
  }
}
