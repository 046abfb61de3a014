// The standard stereo benchmarks as the authors evaluate them: the datasets' training layouts,
// ground truth valid where 0 < gt < 1000 (and non-occluded where the mask is 255, or where the
// KITTI noc ground truth exists), EPE / BP-X / RMSE per image averaged over images, and D1
// (error > 3 px and > 5 % of the ground truth) pooled over all pixels.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "host/error.hpp"
#include "host/image_io.hpp"
#include "waft/stereo.hpp"

namespace fs = std::filesystem;

namespace waft::stereo {

Dataset parse_dataset(const std::string& name) {
  if (name == "middlebury") return Dataset::Middlebury;
  if (name == "eth3d") return Dataset::ETH3D;
  if (name == "kitti2012") return Dataset::KITTI2012;
  if (name == "kitti2015") return Dataset::KITTI2015;
  throw Error("unknown dataset '" + name + "' (use middlebury, eth3d, kitti2012 or kitti2015)");
}

std::pair<int, int> default_eval_tile(Dataset dataset) {
  // configs/eval/*.yaml: CROP_SIZE [480, 640] for ETH3D and KITTI, None for Middlebury.
  return dataset == Dataset::Middlebury ? std::pair<int, int>{0, 0} : std::pair<int, int>{480, 640};
}

namespace {

void need_file(const fs::path& p) {
  if (!fs::is_regular_file(p)) throw Error(p.string() + ": missing (expected by the layout)");
}

// The first of the candidate folders that exists, else an error listing them.
fs::path first_dir(const std::vector<fs::path>& candidates, const std::string& what) {
  for (const auto& c : candidates)
    if (fs::is_directory(c)) return c;
  std::string list;
  for (const auto& c : candidates) list += (list.empty() ? "" : " or ") + c.string();
  throw Error(what + ": no folder " + list);
}

std::vector<std::string> sorted_subdirs(const fs::path& dir) {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_directory()) out.push_back(e.path().filename().string());
  std::sort(out.begin(), out.end());
  return out;
}

std::vector<Sample> scenes(const fs::path& images, const fs::path& gt) {
  std::vector<Sample> out;
  for (const auto& name : sorted_subdirs(images)) {
    Sample s;
    s.name = name;
    s.left = (images / name / "im0.png").string();
    s.right = (images / name / "im1.png").string();
    s.gt_all = (gt / name / "disp0GT.pfm").string();
    s.mask_noc = (gt / name / "mask0nocc.png").string();
    for (const auto& f : {s.left, s.right, s.gt_all, s.mask_noc}) need_file(f);
    out.push_back(std::move(s));
  }
  return out;
}

std::vector<Sample> kitti(const fs::path& root, const char* left, const char* right,
                          const char* occ, const char* noc) {
  const fs::path base = first_dir({root / "training", root}, "KITTI");
  const fs::path l = base / left;
  if (!fs::is_directory(l)) throw Error(l.string() + ": missing (expected by the KITTI layout)");
  std::vector<std::string> frames;
  for (const auto& e : fs::directory_iterator(l)) {
    const std::string f = e.path().filename().string();
    // The benchmark's pairs are the frames *_10.png (the _11 frames are for scene flow).
    if (f.size() > 7 && f.compare(f.size() - 7, 7, "_10.png") == 0) frames.push_back(f);
  }
  std::sort(frames.begin(), frames.end());
  std::vector<Sample> out;
  for (const auto& f : frames) {
    Sample s;
    s.name = f.substr(0, f.size() - 4);
    s.left = (l / f).string();
    s.right = (base / right / f).string();
    s.gt_all = (base / occ / f).string();
    s.gt_noc = (base / noc / f).string();
    for (const auto& p : {s.right, s.gt_all, s.gt_noc}) need_file(p);
    out.push_back(std::move(s));
  }
  return out;
}

bool valid_value(float d) {
  return d > 0.f && d < 1000.f;
}  // false for NaN and inf

}  // namespace

std::vector<Sample> find_samples(Dataset dataset, const std::string& root_dir,
                                 const std::string& split) {
  const fs::path root(root_dir);
  if (!fs::is_directory(root)) throw Error(root_dir + ": no such folder (--root)");
  if (!split.empty() && dataset != Dataset::Middlebury)
    throw Error("--split applies to Middlebury only");
  std::vector<Sample> out;
  switch (dataset) {
    case Dataset::Middlebury: {
      const std::string s = split.empty() ? "F" : split;
      if (s != "Q" && s != "H" && s != "F")
        throw Error("Middlebury split must be Q, H or F, got '" + s + "'");
      const fs::path dir =
          first_dir({root / "MiddEval3" / ("training" + s), root / ("training" + s)}, "Middlebury");
      out = scenes(dir, dir);
      break;
    }
    case Dataset::ETH3D:
      out = scenes(first_dir({root / "two_view_training"}, "ETH3D"),
                   first_dir({root / "two_view_training_gt"}, "ETH3D"));
      break;
    case Dataset::KITTI2012:
      out = kitti(root, "colored_0", "colored_1", "disp_occ", "disp_noc");
      break;
    case Dataset::KITTI2015:
      out = kitti(root, "image_2", "image_3", "disp_occ_0", "disp_noc_0");
      break;
  }
  if (out.empty()) throw Error(root_dir + ": no image pairs found in the dataset's layout");
  return out;
}

GroundTruth load_ground_truth(const Sample& s) {
  GroundTruth g;
  const bool kitti_png = !s.gt_noc.empty();
  g.disparity = kitti_png ? read_disparity(s.gt_all, g.height, g.width)
                          : read_pfm(s.gt_all, g.height, g.width);
  const size_t n = g.disparity.size();
  g.valid_all.resize(n);
  g.valid_noc.resize(n);
  for (size_t i = 0; i < n; ++i) g.valid_all[i] = valid_value(g.disparity[i]);
  if (kitti_png) {
    int h = 0, w = 0;
    const std::vector<float> noc = read_disparity(s.gt_noc, h, w);
    if (h != g.height || w != g.width) throw Error(s.gt_noc + ": size differs from " + s.gt_all);
    for (size_t i = 0; i < n; ++i) g.valid_noc[i] = valid_value(noc[i]) && g.valid_all[i];
  } else if (!s.mask_noc.empty()) {
    const cv::Mat m = read_image_checked(s.mask_noc, cv::IMREAD_GRAYSCALE);
    if (m.rows != g.height || m.cols != g.width)
      throw Error(s.mask_noc + ": size differs from " + s.gt_all);
    for (int y = 0; y < g.height; ++y)
      for (int x = 0; x < g.width; ++x) {
        const size_t i = size_t(y) * g.width + x;
        g.valid_noc[i] = g.valid_all[i] && m.at<uint8_t>(y, x) == 255;
      }
  } else {
    g.valid_noc = g.valid_all;
  }
  return g;
}

Metrics image_metrics(const std::vector<float>& pred, const GroundTruth& gt,
                      const std::vector<uint8_t>& valid) {
  const size_t n = gt.disparity.size();
  if (pred.size() != n || valid.size() != n)
    throw Error("image_metrics: the prediction has " + std::to_string(pred.size()) +
                " values, the ground truth " + std::to_string(n));
  Metrics m;
  double sum = 0, sq = 0;
  size_t b05 = 0, b1 = 0, b2 = 0, b4 = 0;
  for (size_t i = 0; i < n; ++i) {
    if (!valid[i]) continue;
    const double e = std::fabs(double(pred[i]) - gt.disparity[i]);
    ++m.valid;
    sum += e;
    sq += e * e;
    b05 += e > 0.5;
    b1 += e > 1;
    b2 += e > 2;
    b4 += e > 4;
    m.d1_outliers += e > 3 && e / gt.disparity[i] > 0.05;
  }
  if (m.valid == 0) return m;
  const double v = double(m.valid);
  m.epe = sum / v;
  m.rmse = std::sqrt(sq / v);
  m.bp05 = 100.0 * b05 / v;
  m.bp1 = 100.0 * b1 / v;
  m.bp2 = 100.0 * b2 / v;
  m.bp4 = 100.0 * b4 / v;
  m.d1 = 100.0 * m.d1_outliers / v;
  return m;
}

Metrics aggregate_metrics(const std::vector<Metrics>& per_image) {
  Metrics a;
  size_t images = 0;
  for (const Metrics& m : per_image) {
    // As the authors: an image whose mean error is not a number (no valid pixel, or a
    // non-finite prediction) is left out.
    if (m.valid == 0 || !std::isfinite(m.epe)) continue;
    ++images;
    a.epe += m.epe;
    a.rmse += m.rmse;
    a.bp05 += m.bp05;
    a.bp1 += m.bp1;
    a.bp2 += m.bp2;
    a.bp4 += m.bp4;
    a.valid += m.valid;
    a.d1_outliers += m.d1_outliers;
  }
  if (images == 0) return a;
  for (double* x : {&a.epe, &a.rmse, &a.bp05, &a.bp1, &a.bp2, &a.bp4}) *x /= double(images);
  a.d1 = 100.0 * double(a.d1_outliers) / double(a.valid);
  return a;
}

}  // namespace waft::stereo
