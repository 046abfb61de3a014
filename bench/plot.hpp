// waft-bench --plot: the latency breakdown drawn with OpenCV (bars per stage and per kernel
// family with each family's share of the device's peak, and the latency against the number of
// regression iterations when a sweep was run). No plotting library: cv::rectangle, cv::line and
// cv::putText on a white canvas, written as PNG.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace waft {

struct PlotBar {
  std::string label;
  double ms = 0;
  double pct_peak = 0;  // families: % of the FMA peak (compute) or of the copy bandwidth (memory)
  bool memory = false;  // memory-bound family
};

struct SweepPoint {
  int iters = 0;
  double median_ms = 0, min_ms = 0, max_ms = 0;
};

struct PlotData {
  std::string title, subtitle;
  std::vector<PlotBar> stages;    // in graph order
  std::vector<PlotBar> families;  // slowest first
  std::vector<SweepPoint> sweep;  // empty: no sweep panel
};

// Least-squares line through the sweep's medians, and the largest relative distance of a median
// from it (how linear the cost is in the iteration count).
struct LineFit {
  double intercept = 0, slope = 0, max_rel_dev = 0;
};
LineFit fit_line(const std::vector<SweepPoint>& points);

// True when path names a .png file (the only format written).
bool plot_can_write(const std::string& path);

// The picture as a BGR image; its height grows with the number of bars.
cv::Mat render_plot(const PlotData& data);

// render_plot, written to path whole or not at all. Throws waft::Error when it cannot be.
void write_plot(const std::string& path, const PlotData& data);

}  // namespace waft
