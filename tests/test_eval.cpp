// Evaluation: the metrics on hand-checkable cases, the four dataset layouts generated here, and
// `waft-stereo eval` end to end on a synthetic Middlebury-layout dataset built from the tiny
// fixture, whose ground truth is the official disparity plus known offsets.
#include <doctest/doctest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "host/image_io.hpp"
#include "host/npy.hpp"
#include "waft/stereo.hpp"

using namespace waft::stereo;
namespace fs = std::filesystem;

namespace {

fs::path scratch(const std::string& name) {
  const fs::path d =
      fs::temp_directory_path() / ("waft-eval-" + name + "-" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

GroundTruth gt_of(std::vector<float> d) {
  GroundTruth g;
  g.height = 1;
  g.width = int(d.size());
  g.disparity = std::move(d);
  for (float v : g.disparity) g.valid_all.push_back(v > 0 && v < 1000);
  g.valid_noc = g.valid_all;
  return g;
}

void write_png8(const fs::path& p, int h, int w, uint8_t v) {
  cv::imwrite(p.string(), cv::Mat(h, w, CV_8UC3, cv::Scalar(v, v, v)));
}

void write_kitti(const fs::path& p, const std::vector<float>& d, int h, int w) {
  cv::Mat m(h, w, CV_16UC1);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) m.at<uint16_t>(y, x) = uint16_t(std::lround(d[y * w + x] * 256));
  cv::imwrite(p.string(), m);
}

struct Run {
  int rc;
  std::string output;
};

Run cli(const std::string& args) {
  const fs::path log = fs::temp_directory_path() / ("waft-eval-" + std::to_string(::getpid()));
  const int st =
      std::system((std::string(WAFT_CLI) + " " + args + " > " + log.string() + " 2>&1").c_str());
  std::ifstream in(log);
  std::stringstream s;
  s << in.rdbuf();
  fs::remove(log);
  return {WIFEXITED(st) ? WEXITSTATUS(st) : -1, s.str()};
}

}  // namespace

TEST_CASE("eval: metrics of one image and the authors' aggregation, by hand") {
  // Errors 0, 0.6, 3.5, 4 px against ground truth 10, 10, 10, 100; two invalid pixels.
  const GroundTruth g = gt_of({10, 10, 10, 100, 0, std::numeric_limits<float>::infinity(), 1500});
  const std::vector<float> pred = {10, 10.6f, 13.5f, 104, 7, 7, 7};
  const Metrics m = image_metrics(pred, g, g.valid_all);
  CHECK(m.valid == 4);
  CHECK(m.epe == doctest::Approx((0 + 0.6 + 3.5 + 4) / 4).epsilon(1e-6));
  CHECK(m.bp05 == doctest::Approx(75));  // 0.6, 3.5, 4 > 0.5
  CHECK(m.bp1 == doctest::Approx(50));   // 3.5, 4 > 1
  CHECK(m.bp2 == doctest::Approx(50));
  CHECK(m.bp4 == doctest::Approx(0));  // 4 is not > 4
  CHECK(m.d1_outliers == 1);           // 3.5 > 3 and 35 % > 5 %; 4 px is only 4 % of 100
  CHECK(m.d1 == doctest::Approx(25));
  CHECK(m.rmse == doctest::Approx(std::sqrt((0.36 + 12.25 + 16) / 4)).epsilon(1e-6));

  // A second image, one pixel 10 px off; a third without a valid pixel (left out).
  const GroundTruth g2 = gt_of({10});
  const Metrics m2 = image_metrics({20}, g2, g2.valid_all);
  const GroundTruth g3 = gt_of({0, 0});
  const Metrics m3 = image_metrics({1, 1}, g3, g3.valid_all);
  CHECK(m3.valid == 0);
  const Metrics a = aggregate_metrics({m, m2, m3});
  CHECK(a.epe == doctest::Approx((2.025 + 10) / 2));  // averaged over the two images
  CHECK(a.bp1 == doctest::Approx((50 + 100) / 2.0));
  CHECK(a.d1 == doctest::Approx(100.0 * 2 / 5));  // pooled: 2 outliers in 5 pixels
  CHECK(a.rmse == doctest::Approx((m.rmse + 10) / 2));
  CHECK(a.valid == 5);
  CHECK_THROWS_AS(image_metrics({1}, g, g.valid_all), waft::Error);
}

TEST_CASE("eval: the four layouts are found, and the ground truth masks follow the conventions") {
  const fs::path d = scratch("layouts");
  const int h = 4, w = 6;
  // Ground truth: valid 5 px except an inf, a 0 and a 2000; mask: left half non-occluded.
  std::vector<float> gt(h * w, 5.f);
  gt[1] = std::numeric_limits<float>::infinity();
  gt[2] = 0;
  gt[3] = 2000;
  cv::Mat mask(h, w, CV_8UC1, cv::Scalar(0));
  mask(cv::Rect(0, 0, w / 2, h)).setTo(255);
  auto scene = [&](const fs::path& img, const fs::path& gtdir) {
    fs::create_directories(img);
    fs::create_directories(gtdir);
    write_png8(img / "im0.png", h, w, 100);
    write_png8(img / "im1.png", h, w, 90);
    waft::write_disparity((gtdir / "disp0GT.pfm").string(), h, w, gt);
    cv::imwrite((gtdir / "mask0nocc.png").string(), mask);
  };
  for (const char* s : {"Piano", "Adiron"}) {
    scene(d / "mb" / "MiddEval3" / "trainingQ" / s, d / "mb" / "MiddEval3" / "trainingQ" / s);
    scene(d / "eth" / "two_view_training" / s, d / "eth" / "two_view_training_gt" / s);
  }
  const auto mb = find_samples(Dataset::Middlebury, (d / "mb").string(), "Q");
  REQUIRE(mb.size() == 2);
  CHECK(mb[0].name == "Adiron");  // sorted
  CHECK(fs::path(mb[1].gt_all).filename() == "disp0GT.pfm");
  CHECK_THROWS_WITH_AS(find_samples(Dataset::Middlebury, (d / "mb").string(), "H"),
                       doctest::Contains("trainingH"), waft::Error);
  const auto eth = find_samples(Dataset::ETH3D, (d / "eth").string());
  REQUIRE(eth.size() == 2);
  CHECK(eth[0].mask_noc.find("two_view_training_gt") != std::string::npos);
  const GroundTruth g = load_ground_truth(eth[1]);
  size_t all = 0, noc = 0;
  for (size_t i = 0; i < g.valid_all.size(); ++i) {
    all += g.valid_all[i];
    noc += g.valid_noc[i];
  }
  CHECK(all == size_t(h * w - 3));
  CHECK(noc == size_t(h * w / 2 - 2));  // pixels 1 and 2 lie in the left half, 3 does not

  // KITTI: 16-bit PNG ground truth (disparity x 256, 0 = none); noc is a subset of occ.
  std::vector<float> occ(h * w, 7.5f), nocd = occ;
  for (int x = 0; x < w; ++x) nocd[x] = 0;  // first row occluded
  occ[5] = 0;
  for (auto [name, l, r, o, n] :
       {std::tuple{"kitti12", "colored_0", "colored_1", "disp_occ", "disp_noc"},
        std::tuple{"kitti15", "image_2", "image_3", "disp_occ_0", "disp_noc_0"}}) {
    const fs::path t = d / name / "training";
    for (const char* sub : {l, r, o, n}) fs::create_directories(t / sub);
    for (const char* f : {"000001_10.png", "000000_10.png"}) {
      write_png8(t / l / f, h, w, 100);
      write_png8(t / r / f, h, w, 90);
      write_kitti(t / o / f, occ, h, w);
      write_kitti(t / n / f, nocd, h, w);
    }
    write_png8(t / l / "000000_11.png", h, w, 1);  // scene-flow frame: not a benchmark pair
  }
  for (auto [ds, name] :
       {std::pair{Dataset::KITTI2012, "kitti12"}, std::pair{Dataset::KITTI2015, "kitti15"}}) {
    const auto k = find_samples(ds, (d / name).string());
    REQUIRE(k.size() == 2);
    CHECK(k[0].name == "000000_10");
    const GroundTruth kg = load_ground_truth(k[0]);
    CHECK(kg.disparity[6] == 7.5f);
    size_t ka = 0, kn = 0;
    for (size_t i = 0; i < kg.valid_all.size(); ++i) {
      ka += kg.valid_all[i];
      kn += kg.valid_noc[i];
    }
    CHECK(ka == size_t(h * w - 1));
    CHECK(kn == size_t(h * w - w));
  }
  fs::remove(d / "kitti15" / "training" / "disp_noc_0" / "000001_10.png");
  CHECK_THROWS_WITH_AS(find_samples(Dataset::KITTI2015, (d / "kitti15").string()),
                       doctest::Contains("000001_10.png"), waft::Error);
  CHECK_THROWS_WITH_AS(find_samples(Dataset::ETH3D, (d / "none").string()),
                       doctest::Contains("no such folder"), waft::Error);
  CHECK_THROWS_AS(parse_dataset("sceneflow"), waft::Error);
  fs::remove_all(d);
}

TEST_CASE("eval: waft-stereo eval on a synthetic Middlebury dataset reports the known errors") {
  // Three scenes from the fixture pair: ground truth = the official disparity + 0, + 1.5 and
  // + 3.5 px. The engine matches the official disparity to ~1e-4 px, so each scene's errors
  // are known: EPE = offset, BP-X = 100 % where offset > X, D1 from the ground truth itself.
  const std::string fx = std::string(WAFT_TEST_DATA) + "/official-tiny-s";
  const waft::NpyArray ref = waft::read_npy(fx + "/in_64x96/disp_pred_f64.npy");
  const int h = int(ref.shape[ref.shape.size() - 2]), w = int(ref.shape.back());
  const fs::path d = scratch("cli");
  const std::vector<std::pair<std::string, float>> scenes = {
      {"a_exact", 0.f}, {"b_plus1.5", 1.5f}, {"c_plus3.5", 3.5f}};
  cv::Mat mask(h, w, CV_8UC1, cv::Scalar(255));
  mask(cv::Rect(0, 0, w / 4, h)).setTo(128);  // left quarter occluded
  size_t d1_all = 0, valid_all = 0, valid_noc_first = 0;
  for (const auto& [name, off] : scenes) {
    const fs::path s = d / "MiddEval3" / "trainingQ" / name;
    fs::create_directories(s);
    fs::copy_file(fx + "/in_64x96/left.png", s / "im0.png");
    fs::copy_file(fx + "/in_64x96/right.png", s / "im1.png");
    std::vector<float> gt(ref.data.size());
    for (size_t i = 0; i < gt.size(); ++i) {
      gt[i] = ref.data[i] + off;
      if (gt[i] > 0 && gt[i] < 1000) {
        ++valid_all;
        d1_all += off > 3 && off / gt[i] > 0.05;
        valid_noc_first += off == 0.f && int(i % size_t(w)) >= w / 4;
      }
    }
    waft::write_disparity((s / "disp0GT.pfm").string(), h, w, gt);
    cv::imwrite((s / "mask0nocc.png").string(), mask);
  }
  const fs::path json = d / "out.json", csv = d / "out.csv";
  const Run r = cli("eval --dataset middlebury --split Q --root " + d.string() + " --weights " +
                    fx + "/model.pth --config " + fx + "/config.yaml --json " + json.string() +
                    " --csv " + csv.string());
  REQUIRE_MESSAGE(r.rc == 0, r.output);
  MESSAGE(r.output);
  std::ifstream jf(json);
  const auto j = nlohmann::json::parse(jf);
  REQUIRE(j["scenes"].size() == 3);
  const double tol = 1e-3;
  for (size_t k = 0; k < 3; ++k) {
    const auto& s = j["scenes"][k];
    const double off = scenes[k].second;
    CHECK(s["name"] == scenes[k].first);
    for (const char* set : {"all", "noc"}) {
      CHECK(std::fabs(s[set]["epe"].get<double>() - off) < tol);
      CHECK(std::fabs(s[set]["rmse"].get<double>() - off) < tol);
      CHECK(s[set]["bp-0.5"].get<double>() == doctest::Approx(off > 0.5 ? 100 : 0));
      CHECK(s[set]["bp-1"].get<double>() == doctest::Approx(off > 1 ? 100 : 0));
      CHECK(s[set]["bp-2"].get<double>() == doctest::Approx(off > 2 ? 100 : 0));
      CHECK(s[set]["bp-4"].get<double>() == doctest::Approx(0));
    }
  }
  CHECK(j["scenes"][0]["noc"]["valid_pixels"].get<size_t>() == valid_noc_first);
  CHECK(valid_noc_first > size_t(h * w / 2));
  CHECK(std::fabs(j["all"]["epe"].get<double>() - (0 + 1.5 + 3.5) / 3) < tol);
  // D1 pooled over the three scenes, from the ground truth (a pixel may sit on the 5 % edge).
  const double d1 = 100.0 * double(d1_all) / double(valid_all);
  CHECK(std::fabs(j["all"]["d1"].get<double>() - d1) <= 100.0 * 2 / double(valid_all));
  std::ifstream cf(csv);
  std::string header;
  std::getline(cf, header);
  CHECK(header == "scene,set,epe,bp-0.5,bp-1,bp-2,bp-4,d1,rmse,valid_pixels");
  CHECK(r.output.find("overall") != std::string::npos);

  // Bad input: an unknown dataset, a missing root, a wrong split; no JSON written.
  fs::remove(json);
  for (const std::string& bad :
       std::vector<std::string>{"--dataset sceneflow --root " + d.string(),
                                std::string("--dataset middlebury --root /no/such/dir"),
                                "--dataset middlebury --split X --root " + d.string(),
                                "--dataset eth3d --root " + d.string()}) {
    const Run b = cli("eval " + bad + " --weights " + fx + "/model.pth --json " + json.string());
    CHECK_MESSAGE(b.rc != 0, bad);
    CHECK_MESSAGE(b.output.find("error") != std::string::npos, b.output);
    CHECK(!fs::exists(json));
  }
  fs::remove_all(d);
}

TEST_CASE("geometry: a tilted plane's disparity gives its depth and a point cloud on the plane") {
  // The plane 0.2 X + 0.1 Y + Z = 2 seen by a camera with fx = 100, fy = 110, cx = 31.5,
  // cy = 23.5 and a 0.1 m baseline. Its disparity at (u, v) is fx b / Z(u, v), with
  // 1 / Z = (0.2 (u - cx) / fx + 0.1 (v - cy) / fy + 1) / 2.
  const fs::path d = scratch("geometry");
  std::ofstream(d / "K.txt") << "100 0 31.5 0 110 23.5 0 0 1\n0.1\n";
  const Calibration c = read_calibration((d / "K.txt").string());
  CHECK(c.fx() == 100);
  CHECK(c.cy() == 23.5);
  CHECK(c.baseline == doctest::Approx(0.1));
  const int h = 48, w = 64;
  std::vector<float> disp(h * w), rgb(h * w * 3, 200.f);
  std::vector<double> z(h * w);
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u) {
      const double inv = (0.2 * (u - 31.5) / 100 + 0.1 * (v - 23.5) / 110 + 1) / 2;
      z[v * w + u] = 1 / inv;
      disp[v * w + u] = float(100 * 0.1 * inv);
    }
  disp[7] = -1.f;  // no depth for a negative disparity
  const std::vector<float> depth = disparity_to_depth(h, w, disp, c);
  double max_rel = 0;
  size_t expect_points = 0;
  const double z_far = 2.0;  // cuts the far part of the plane
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u) {
      const size_t i = size_t(v) * w + u;
      if (u - disp[i] < 0 || disp[i] <= 0) {
        CHECK(depth[i] == 0.f);  // the match leaves the right image
        continue;
      }
      max_rel = std::max(max_rel, std::fabs(depth[i] - z[i]) / z[i]);
      expect_points += depth[i] <= z_far;
    }
  MESSAGE("plane depth: max relative error " << max_rel);
  CHECK(max_rel < 1e-6);
  const fs::path ply = d / "cloud.ply";
  const size_t n = write_point_cloud(ply.string(), h, w, depth, rgb, c, z_far);
  CHECK(n == expect_points);
  CHECK(n > size_t(h * w / 4));
  CHECK(n < size_t(h * w));  // z_far removed some
  // Read it back: a binary PLY header, then n points of 3 floats and 3 bytes, each on the plane.
  std::ifstream in(ply, std::ios::binary);
  std::string line;
  size_t count = 0;
  while (std::getline(in, line) && line != "end_header")
    if (line.rfind("element vertex ", 0) == 0) count = std::stoul(line.substr(15));
  REQUIRE(count == n);
  double worst = 0;
  for (size_t k = 0; k < n; ++k) {
    float p[3];
    unsigned char col[3];
    in.read(reinterpret_cast<char*>(p), 12);
    in.read(reinterpret_cast<char*>(col), 3);
    REQUIRE(in);
    worst = std::max(worst, std::fabs(0.2 * p[0] + 0.1 * p[1] + p[2] - 2.0));
    CHECK(p[2] <= z_far + 1e-6);
    CHECK(col[0] == 200);
  }
  MESSAGE("plane points: " << n << ", largest distance from the plane " << worst << " m");
  CHECK(worst < 1e-5);
  // Broken calibration files are refused by name.
  std::ofstream(d / "bad.txt") << "1 2 3\n0.1\n";
  CHECK_THROWS_WITH_AS(read_calibration((d / "bad.txt").string()), doctest::Contains("line 1"),
                       waft::Error);
  std::ofstream(d / "bad2.txt") << "100 0 31.5 0 110 23.5 0 0 1\n-3\n";
  CHECK_THROWS_WITH_AS(read_calibration((d / "bad2.txt").string()), doctest::Contains("baseline"),
                       waft::Error);
  fs::remove_all(d);
}

TEST_CASE("geometry: waft-stereo run --calib --depth --cloud agrees with its own disparity") {
  const std::string fx = std::string(WAFT_TEST_DATA) + "/official-tiny-s";
  const fs::path d = scratch("run-depth");
  std::ofstream(d / "K.txt") << "120 0 47.5 0 120 31.5 0 0 1\n0.2\n";
  const std::string in = fx + "/in_64x96";
  const std::string base = "run --weights " + fx + "/model.pth --config " + fx +
                           "/config.yaml --left " + in + "/left.png --right " + in +
                           "/right.png --out " + (d / "disp.pfm").string() + " --quiet";
  const Run no_calib = cli(base + " --depth " + (d / "depth.npy").string());
  CHECK(no_calib.rc != 0);
  CHECK(no_calib.output.find("--calib") != std::string::npos);
  CHECK(!fs::exists(d / "disp.pfm"));
  const Run r =
      cli(base + " --calib " + (d / "K.txt").string() + " --depth " + (d / "depth.npy").string() +
          " --cloud " + (d / "c.ply").string() + " --z-far 1000");
  REQUIRE_MESSAGE(r.rc == 0, r.output);
  int h = 0, w = 0;
  const std::vector<float> disp = waft::read_pfm((d / "disp.pfm").string(), h, w);
  const waft::NpyArray depth = waft::read_npy((d / "depth.npy").string());
  REQUIRE(depth.data.size() == disp.size());
  size_t valid = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const size_t i = size_t(y) * w + x;
      const double want = disp[i] > 0 && x - disp[i] >= 0 ? 120 * 0.2 / disp[i] : 0;
      CHECK(depth.data[i] == doctest::Approx(want).epsilon(1e-6));
      valid += want > 0 && want <= 1000;
    }
  std::ifstream ply(d / "c.ply", std::ios::binary);
  std::string line;
  size_t count = 0;
  while (std::getline(ply, line) && line != "end_header")
    if (line.rfind("element vertex ", 0) == 0) count = std::stoul(line.substr(15));
  CHECK(count == valid);
  fs::remove_all(d);
}
