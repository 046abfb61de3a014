// End-to-end parity on the official tiny-s fixture: the checkpoint in the official format, the
// synthetic pairs, and the float64 outputs and intermediates the official code computed. Our
// float32 run is compared with the float64 reference at a tolerance stated relative to the
// official float32 run's own distance from it (checks.json).
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "host/npy.hpp"
#include "model/waft.hpp"
#include "tests/harness.hpp"

using namespace waft;

namespace {

const std::string kTiny = std::string(WAFT_TEST_DATA) + "/official-tiny-s";

std::vector<float> load_rgb(const std::string& path, int& h, int& w) {
  cv::Mat bgr = cv::imread(path, cv::IMREAD_COLOR);
  REQUIRE_MESSAGE(!bgr.empty(), path);
  cv::Mat rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  h = rgb.rows;
  w = rgb.cols;
  std::vector<float> v(size_t(h) * w * 3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c) v[(size_t(y) * w + x) * 3 + c] = rgb.at<cv::Vec3b>(y, x)[c];
  return v;
}

// (1, C, H, W) -> [H, W, C]; (1, H, W) and token-major arrays stay as they are.
std::vector<float> to_nhwc(const NpyArray& a) {
  if (a.shape.size() != 4) return a.data;
  const int64_t N = a.shape[0], C = a.shape[1], H = a.shape[2], W = a.shape[3];
  std::vector<float> o(a.data.size());
  for (int64_t n = 0; n < N; ++n)
    for (int64_t c = 0; c < C; ++c)
      for (int64_t y = 0; y < H; ++y)
        for (int64_t x = 0; x < W; ++x)
          o[((n * H + y) * W + x) * C + c] = a.data[((n * C + c) * H + y) * W + x];
  return o;
}

double max_abs(const std::vector<float>& v) {
  double m = 0;
  for (float x : v) m = std::max(m, double(std::fabs(x)));
  return m;
}

}  // namespace

TEST_CASE("model: tiny-s end to end matches the official float64 outputs") {
  auto dev = test::device();
  LoadOptions lo;
  lo.config_path = kTiny + "/config.yaml";
  auto model = WaftModel::load(dev, kTiny + "/model.pth", lo);
  std::ifstream cj(kTiny + "/checks.json");
  const auto checks = nlohmann::json::parse(cj);
  for (const std::string input : {"in_53x75", "in_64x96"}) {
    const std::string dir = kTiny + "/" + input;
    int h = 0, w = 0, h2 = 0, w2 = 0;
    const auto left = load_rgb(dir + "/left.png", h, w);
    const auto right = load_rgb(dir + "/right.png", h2, w2);
    REQUIRE((h == h2 && w == w2));
    WaftGraphOptions go;
    go.keep_intermediates = true;
    go.read_init_logits = true;
    WaftGraph graph(*model, h, w, go);
    const WaftOutputs out = graph.run(left, right);
    const auto& f32err = checks["cases"][input]["f32_vs_f64_max_abs"];
    // Intermediates: relative to their own scale (the float32 run's error there is unrecorded).
    for (const std::string n : {"pos_embed", "enc_feat0", "enc_feat3", "fmap1", "fmap2", "net",
                                "prop_hidden", "disp_soft_argmax", "iter0_warped_fmap2"}) {
      const TensorId t = graph.intermediate(n);
      REQUIRE_MESSAGE(t != kNoTensor, n);
      const auto ref = to_nhwc(read_npy(dir + "/" + n + "_f64.npy"));
      const double scale = max_abs(ref);
      test::check_close(graph.graph().read(t), ref, 1e-4 * scale, 0, input + " " + n);
    }
    // Outputs: within 20x the official float32 run's distance from float64 (plus a floor of
    // 1e-5 of the value range).
    auto output = [&](const std::string& n, const std::vector<float>& got) {
      const auto ref = to_nhwc(read_npy(dir + "/" + n + "_f64.npy"));
      const double tol = 20 * f32err[n].get<double>() + 1e-5 * max_abs(ref);
      test::check_close(got, ref, tol, 0, input + " " + n);
    };
    output("disp_pred", out.disparity);
    output("init", out.init_logits);
    for (size_t t = 0; t < out.iter_disparity.size(); ++t) {
      output("delta_disp_preds_" + std::to_string(t), out.iter_disparity[t]);
      output("delta_info_preds_" + std::to_string(t), out.iter_info[t]);
    }
    CHECK(out.iter_disparity.size() == 2);
  }
}
