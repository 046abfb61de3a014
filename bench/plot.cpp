#include "bench/plot.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "host/atomic_file.hpp"
#include "host/error.hpp"

namespace waft {

namespace {

constexpr int kWidth = 1000;
constexpr int kMargin = 20;
constexpr int kLabelW = 150;  // label column
constexpr int kGaugeW = 120;  // "% of peak" gauge of the family rows
constexpr int kRow = 24;
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;
constexpr double kSmall = 0.45;

const cv::Scalar kBlack(0, 0, 0), kGrey(150, 150, 150), kLight(225, 225, 225);
const cv::Scalar kCompute(180, 119, 31);  // BGR: blue for the FMA-bound families
const cv::Scalar kMemory(14, 127, 255);   // BGR: orange for the memory-bound ones
const cv::Scalar kStage(120, 120, 120);

void text(cv::Mat& img, const std::string& s, int x, int y, double scale = kSmall,
          const cv::Scalar& c = kBlack, int thickness = 1) {
  cv::putText(img, s, {x, y}, kFont, scale, c, thickness, cv::LINE_AA);
}

int text_width(const std::string& s, double scale = kSmall, int thickness = 1) {
  int base = 0;
  return cv::getTextSize(s, kFont, scale, thickness, &base).width;
}

void text_right(cv::Mat& img, const std::string& s, int right, int y, double scale = kSmall,
                const cv::Scalar& c = kBlack) {
  text(img, s, right - text_width(s, scale), y, scale, c);
}

std::string fmt(const char* f, double v) {
  char b[64];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

std::string ms_text(double ms) {
  return ms >= 100 ? fmt("%.0f ms", ms) : ms >= 1 ? fmt("%.1f ms", ms) : fmt("%.2f ms", ms);
}

// 1, 2 or 5 times a power of ten, at least x.
double nice_step(double x) {
  if (x <= 0) return 1;
  const double p = std::pow(10.0, std::floor(std::log10(x)));
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (m * p >= x) return m * p;
  return 10 * p;
}

// Horizontal bars: label | bar scaled to the largest | value text [| gauge of % of peak].
int draw_bars(cv::Mat& img, int y, const std::string& heading, const std::vector<PlotBar>& bars,
              bool families) {
  text(img, heading, kMargin, y + 18, 0.55, kBlack, 1);
  if (families) {
    // Legend, right-aligned on the heading line.
    int x = kWidth - kMargin;
    for (const auto& [name, colour] : {std::pair<std::string, cv::Scalar>{"memory-bound", kMemory},
                                       {"compute-bound", kCompute}}) {
      x -= text_width(name);
      text(img, name, x, y + 18);
      x -= 18;
      cv::rectangle(img, {x, y + 7}, {x + 12, y + 19}, colour, cv::FILLED);
      x -= 14;
    }
  }
  y += 28;
  double total = 0, largest = 0;
  for (const PlotBar& b : bars) {
    total += b.ms;
    largest = std::max(largest, b.ms);
  }
  const int x0 = kMargin + kLabelW;
  const int value_w = 150;
  const int right = kWidth - kMargin - (families ? kGaugeW + 70 : 0) - value_w;
  const int bar_w = right - x0;
  // Column headings.
  text(img, "device time, share of the total", x0, y + 10, 0.4, kGrey);
  if (families)
    text_right(img, "% of the FMA peak (compute) or copy bandwidth (memory)", kWidth - kMargin,
               y + 10, 0.4, kGrey);
  y += 16;
  for (const PlotBar& b : bars) {
    text_right(img, b.label, x0 - 8, y + 15);
    const int w = largest > 0 ? std::max(1, int(std::lround(bar_w * b.ms / largest))) : 1;
    const cv::Scalar colour = !families ? kStage : b.memory ? kMemory : kCompute;
    cv::rectangle(img, {x0, y + 3}, {x0 + w, y + kRow - 4}, colour, cv::FILLED);
    const std::string v =
        ms_text(b.ms) + (total > 0 ? fmt("  %.1f%%", 100 * b.ms / total) : std::string());
    text(img, v, x0 + w + 6, y + 15);
    if (families) {
      // A gauge from 0 to 100 % of the ceiling that bounds this family.
      const int gx = kWidth - kMargin - kGaugeW;
      const double f = std::clamp(b.pct_peak / 100.0, 0.0, 1.0);
      cv::rectangle(img, {gx, y + 5}, {gx + kGaugeW, y + kRow - 6}, kLight, cv::FILLED);
      cv::rectangle(img, {gx, y + 5}, {gx + int(std::lround(kGaugeW * f)), y + kRow - 6}, colour,
                    cv::FILLED);
      cv::rectangle(img, {gx, y + 5}, {gx + kGaugeW, y + kRow - 6}, kGrey, 1);
      text_right(img, fmt("%.0f%%", b.pct_peak), gx - 6, y + 15);
    }
    y += kRow;
  }
  cv::line(img, {x0, y - int(bars.size()) * kRow}, {x0, y}, kGrey, 1);
  return y + 10;
}

int draw_sweep(cv::Mat& img, int y, const std::vector<SweepPoint>& pts) {
  text(img, "End-to-end latency against regression iterations (median, min-max)", kMargin, y + 18,
       0.55);
  y += 30;
  const int h = 240;
  const int left = kMargin + 80, right = kWidth - kMargin - 40, top = y + 30, bottom = y + h;
  double ymax = 0;
  int tmax = 1;
  for (const SweepPoint& p : pts) {
    ymax = std::max(ymax, p.max_ms);
    tmax = std::max(tmax, p.iters);
  }
  const bool secs = ymax >= 2000;
  const double unit = secs ? 1000 : 1;
  const double step = nice_step(ymax * 1.1 / unit / 5);
  const double ytop = step * std::ceil(ymax * 1.1 / unit / step);
  auto px = [&](double t) { return left + int(std::lround((right - left) * t / tmax)); };
  auto py = [&](double ms) {
    return bottom - int(std::lround((bottom - top) * (ms / unit) / ytop));
  };
  // Grid and y ticks.
  for (double v = 0; v <= ytop + 1e-9; v += step) {
    const int yy = py(v * unit);
    cv::line(img, {left, yy}, {right, yy}, kLight, 1);
    text_right(img, secs ? fmt(step < 1 ? "%.1f" : "%.0f", v) : fmt("%.0f", v), left - 8, yy + 5);
  }
  text(img, secs ? "latency (s)" : "latency (ms)", kMargin, top - 14, 0.45, kGrey);
  cv::line(img, {left, top}, {left, bottom}, kBlack, 1);
  cv::line(img, {left, bottom}, {right, bottom}, kBlack, 1);
  for (const SweepPoint& p : pts) {
    cv::line(img, {px(p.iters), bottom}, {px(p.iters), bottom + 5}, kBlack, 1);
    const std::string s = std::to_string(p.iters);
    text(img, s, px(p.iters) - text_width(s) / 2, bottom + 20);
  }
  text_right(img, "iterations T", right, bottom + 38, 0.45, kGrey);
  const LineFit fit = fit_line(pts);
  if (pts.size() >= 2) {
    cv::line(img, {px(0), py(fit.intercept)}, {px(tmax), py(fit.intercept + fit.slope * tmax)},
             kGrey, 1, cv::LINE_AA);
    text_right(img,
               "grey line, least squares: " + ms_text(fit.intercept) + " + " + ms_text(fit.slope) +
                   " per iteration" + fmt(" (largest deviation %.1f%%)", 100 * fit.max_rel_dev),
               right, top - 14, 0.45, kGrey);
  }
  for (size_t i = 0; i < pts.size(); ++i) {
    const SweepPoint& p = pts[i];
    const cv::Point c(px(p.iters), py(p.median_ms));
    if (i > 0)
      cv::line(img, {px(pts[i - 1].iters), py(pts[i - 1].median_ms)}, c, kCompute, 2, cv::LINE_AA);
    cv::line(img, {c.x, py(p.min_ms)}, {c.x, py(p.max_ms)}, kCompute, 1);
    cv::circle(img, c, 4, kCompute, cv::FILLED, cv::LINE_AA);
    const std::string s = secs ? fmt("%.2f s", p.median_ms / 1000) : ms_text(p.median_ms);
    // Below and right of the point, or above and left of it at the right edge.
    if (c.x + 8 + text_width(s) > kWidth - 4)
      text(img, s, c.x - 10 - text_width(s), c.y - 8);
    else
      text(img, s, c.x + 8, c.y + 18);
  }
  return bottom + 50;
}

}  // namespace

LineFit fit_line(const std::vector<SweepPoint>& points) {
  LineFit f;
  const double n = double(points.size());
  if (points.size() < 2) {
    if (!points.empty()) f.intercept = points[0].median_ms;
    return f;
  }
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (const SweepPoint& p : points) {
    sx += p.iters;
    sy += p.median_ms;
    sxx += double(p.iters) * p.iters;
    sxy += p.iters * p.median_ms;
  }
  const double d = n * sxx - sx * sx;
  f.slope = d != 0 ? (n * sxy - sx * sy) / d : 0;
  f.intercept = (sy - f.slope * sx) / n;
  for (const SweepPoint& p : points) {
    const double line = f.intercept + f.slope * p.iters;
    if (p.median_ms > 0)
      f.max_rel_dev = std::max(f.max_rel_dev, std::fabs(p.median_ms - line) / p.median_ms);
  }
  return f;
}

bool plot_can_write(const std::string& path) {
  if (path.size() < 5) return false;
  std::string ext = path.substr(path.size() - 4);
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  return ext == ".png";
}

cv::Mat render_plot(const PlotData& d) {
  int h = 70 + 54 + int(d.stages.size()) * kRow + 54 + int(d.families.size()) * kRow + 20;
  if (!d.sweep.empty()) h += 350;
  cv::Mat img(h, kWidth, CV_8UC3, cv::Scalar(255, 255, 255));
  text(img, d.title, kMargin, 32, 0.65, kBlack, 2);
  // The subtitle (device name, ceilings, the inference's share) shrinks to fit the width.
  const double sub_scale =
      std::min(0.45, 0.45 * (kWidth - 2 * kMargin) / std::max(1, text_width(d.subtitle, 0.45)));
  text(img, d.subtitle, kMargin, 56, sub_scale, kGrey);
  int y = 70;
  y = draw_bars(img, y, "Device time per stage", d.stages, false);
  y = draw_bars(img, y, "Device time per kernel family, and its share of the device's ceiling",
                d.families, true);
  if (!d.sweep.empty()) draw_sweep(img, y, d.sweep);
  return img;
}

void write_plot(const std::string& path, const PlotData& data) {
  if (!plot_can_write(path)) throw Error("--plot " + path + ": expected a .png file name");
  const cv::Mat img = render_plot(data);
  write_atomically(path, ".png", [&](const std::string& tmp) {
    bool ok = false;
    try {
      ok = cv::imwrite(tmp, img, {cv::IMWRITE_PNG_COMPRESSION, 9});
    } catch (const cv::Exception& e) {
      throw Error(path + ": cannot write the plot (" + e.what() + ")");
    }
    if (!ok) throw Error(path + ": cannot write the plot");
  });
}

}  // namespace waft
