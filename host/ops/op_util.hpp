// Small helpers shared by the op launchers.
#pragma once

#include <algorithm>
#include <chrono>
#include <cstddef>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "host/device.hpp"
#include "host/graph.hpp"
#include "host/tuning_db.hpp"

namespace waft::ops {

enum class Act { None = 0, Gelu = 1, Silu = 2 };  // matches ACT_* in kernels/common.cl

// "gelu", "silu"; "" for none (tuning keys, listings).
inline const char* act_name(Act a) {
  switch (a) {
    case Act::None:
      return "";
    case Act::Gelu:
      return "gelu";
    case Act::Silu:
      return "silu";
  }
  return "";
}

// The epilogue flags of the GEMM, conv2d and Winograd kernels' `epi` argument (kernels/common.cl,
// EPI_RUNTIME: one program for every epilogue): bit 0 bias, 1 scale, 2 residual, bits 3 and up
// the activation.
inline int epilogue_flags(bool bias, bool scale, bool residual, Act act) {
  return int(bias) | int(scale) << 1 | int(residual) << 2 | static_cast<int>(act) << 3;
}
inline Act epilogue_act(int flags) {
  return static_cast<Act>(flags >> 3);
}
// The build options of those families: the activations `acts` (a mask of 1 << Act) compiled in,
// of which the flags pick one or none.
inline int act_bit(Act a) {
  return a == Act::None ? 0 : 1 << static_cast<int>(a);
}
inline std::string epilogue_options(int acts) {
  return "-DEPI_RUNTIME -DEPI_ACTS=" + std::to_string(acts);
}

inline size_t round_up(size_t v, size_t m) {
  return (v + m - 1) / m * m;
}
inline int ceil_div(int a, int b) {
  return (a + b - 1) / b;
}

// A 3-D launch over the rows of images, (x, row, image): x_items work-items along a row (rounded
// up to the group), `group` of them per work-group. The CPU forms of the per-pixel kernels take
// their row and image from the grid instead of dividing a flat index.
inline void row_launch(NodeDesc& node, size_t x_items, size_t rows, size_t images, size_t group) {
  node.global = {round_up(x_items, group), rows, images};
  node.local = {group, 1, 1};
}

// `preferred` work-items a group, halved until the device's limits take it: for the 1-D kernels
// whose results do not depend on the group size.
inline size_t group_1d(Graph& g, size_t preferred) {
  const DeviceInfo& info = g.device().info();
  size_t n = preferred;
  while (n > 1 && (n > info.max_work_group_size || n > info.max_work_item_sizes[0])) n /= 2;
  return n;
}

// Lets the memory plan write `out` over `residual` (NodeDesc::residual_arg) where the two are one
// shape and the residual's channels are the output's: for the launchers whose kernels add the
// residual in the epilogue, each element read just before the same work-item writes it. The
// pair's arguments are found among node.args (the residual as an input, the output as an
// output, each exactly once); nothing is marked otherwise, or when the add is already in place.
inline void allow_residual_in_place(Graph& g, NodeDesc& node, TensorId residual,
                                    int residual_offset, TensorId out, int out_offset) {
  if (residual == kNoTensor || residual == out || residual_offset != out_offset ||
      !(g.shape(residual) == g.shape(out)))
    return;
  int r = -1, o = -1, found_r = 0, found_o = 0;
  for (size_t i = 0; i < node.args.size(); ++i) {
    const Arg& a = node.args[i];
    if (a.kind == Arg::Kind::In && a.tensor == residual) r = int(i), ++found_r;
    if (a.kind == Arg::Kind::Out && a.tensor == out) o = int(i), ++found_o;
  }
  if (found_r != 1 || found_o != 1) return;
  node.residual_arg = r;
  node.residual_out_arg = o;
}

// Throws waft::Error("<op> '<name>': <what>") when cond is false.
inline void require(bool cond, const std::string& op, const std::string& name,
                    const std::string& what) {
  if (!cond) throw Error(op + " '" + name + "': " + what);
}

// One run of a tuner candidate's graph: its device time in ms.
inline double tuner_run_ms(Graph& g) {
  g.run();
  double ms = 0;
  for (const auto& t : g.node_timings()) ms += t.ms;
  return ms;
}

// The tuners' timer: the candidates' compiled graphs (the heuristic's first) timed in
// interleaved rounds, each round running every candidate still in the race once, so that a
// burst of other load falls on all of them alike instead of on whichever was being timed (timed
// one after the other, choices tuned on a loaded machine stuck and cost DAv2S-4 up to 1.5x,
// bench/RESULTS.md). A candidate's figure is the device time of its fastest run (the minimum
// is the least disturbed by other load). Rounds go on until every candidate in the race has
// min_runs runs and min_total_ms of them, at most max_runs: a candidate that has its quota
// stops (keeping it racing until all have theirs would be fairer and nearly doubled the tuning
// time, 9-13 s -> 21 s at 544x960, 2026-12-15). From the second round a candidate whose
// fastest is above 1.5x the best so far leaves the race (its figure stays). One untimed run of
// each first: PoCL compiles the work-group functions at the first launch.
inline std::vector<double> tuner_race_ms(const std::vector<std::unique_ptr<Graph>>& graphs,
                                         int min_runs, int max_runs, double min_total_ms) {
  const size_t n = graphs.size();
  std::vector<double> best(n, 1e30), total(n, 0.0);
  std::vector<bool> racing(n, true);
  for (const auto& g : graphs) g->run();
  for (int r = 0; r < max_runs; ++r) {
    for (size_t i = 0; i < n; ++i) {
      if (!racing[i]) continue;
      const double ms = tuner_run_ms(*graphs[i]);
      best[i] = std::min(best[i], ms);
      total[i] += ms;
    }
    const double leader = *std::min_element(best.begin(), best.end());
    bool any = false;
    for (size_t i = 0; i < n; ++i) {
      if (!racing[i]) continue;
      if (r >= 1 && best[i] > 1.5 * leader) racing[i] = false;
      if (r + 1 >= min_runs && total[i] >= min_total_ms) racing[i] = false;
      any = any || racing[i];
    }
    if (!any) break;
  }
  return best;
}

// The tuners' choice from tuner_race_ms's figures (the heuristic's first): the fastest of the
// candidates that beat the heuristic by the margin (ms < margin * ms[0]), else the heuristic,
// so that noise alone does not move a choice.
inline size_t tuner_pick(const std::vector<double>& ms, double margin) {
  size_t best = 0;
  for (size_t i = 1; i < ms.size(); ++i)
    if (ms[i] < ms[best] && ms[i] < margin * ms[0]) best = i;
  return best;
}

// The candidates `which` run alternately `rounds` more times, their figures in ms (the minima)
// updated in place: the confirmation a pick gets against the figures it is compared with.
inline void tuner_rerun(const std::vector<std::unique_ptr<Graph>>& graphs, std::vector<double>& ms,
                        const std::vector<size_t>& which, int rounds) {
  for (int r = 0; r < rounds; ++r)
    for (const size_t i : which) ms[i] = std::min(ms[i], tuner_run_ms(*graphs[i]));
}

// tuner_pick, with a pick other than the heuristic confirmed: the two are run alternately
// `rounds` more times and their figures (the minima) updated, and the pick stands only if it
// still beats the heuristic by the margin, else the heuristic is kept (no other candidate can
// then pass: the pick had the lowest figure). Figures only go down, so what this corrects is a
// heuristic's figure inflated by other load: the race drops a candidate after two runs when it
// is 1.5x behind the leader, and on a busy Zen 3 (2026-12-18) `tune --force` moved 5 of 17
// choices off the heuristic with figures 1.1-1.8x apart, for tiles that measure alike when the
// host is quiet. ms is updated in place.
inline size_t tuner_confirmed_pick(const std::vector<std::unique_ptr<Graph>>& graphs,
                                   std::vector<double>& ms, double margin, int rounds = 3) {
  const size_t pick = tuner_pick(ms, margin);
  if (pick == 0) return 0;
  tuner_rerun(graphs, ms, {0, pick}, rounds);
  return tuner_pick(ms, margin);
}

// The frame every tuner's measurement has: the budget asked for the candidates (nothing is built
// when it refuses), the progress line "waft: tuning <subject> on <device> (once per device;
// WAFT_TUNE=off skips) ..." while they are built and raced, and at the end the choice with the
// seconds taken, charged to the budget. The caller holds the database's measuring() lock.
class TuningRun {
 public:
  TuningRun(Graph& g, const std::string& budget_key, size_t candidates, const std::string& subject)
      : db_(g.device().tuning_db()), candidates_(candidates) {
    granted_ = db_.budget_allows(budget_key, candidates);
    if (!granted_) return;
    start_ = std::chrono::steady_clock::now();
    std::cerr << "waft: tuning " << subject << " on " << g.device().info().name
              << " (once per device; WAFT_TUNE=off skips) ..." << std::flush;
  }
  // False: the budget refused; the tuner keeps its heuristic, unstored.
  bool granted() const { return granted_; }
  // Ends the progress line with " <choice> (<details>; <seconds> s)" and charges the budget.
  void finish(const std::string& choice, const std::string& details) {
    const double secs =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    std::cerr << " " << choice << " (" << details << "; " << secs << " s)\n";
    db_.charge(secs, candidates_);
  }

 private:
  TuningDb& db_;
  size_t candidates_;
  bool granted_ = false;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace waft::ops
