#include "host/ops/conv2d.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "host/ops/winograd.hpp"

namespace waft::ops {

namespace {

// The Winograd tuner's shape classes, each measured on one of the network's 3x3 stride-1
// convolutions (with bias) at a 272 x 480 input. What decides between F(4x4) and F(6x6) is the
// size of the transformed weights U (alpha^2 x cin x cout floats, read once per pass of a run of
// tiles) against the scratch that bounds a run (alpha^2 x cin x tiles floats, host/ops/
// winograd.cpp): 48 -> 48 channels over a half-resolution map (the DPT refinements, the most
// frequent) have U within L2 and many tiles; 384 -> 384 over a 1/16 map (the iteration ViTs'
// last patch embedding) have 36 MiB of U at F(6x6) and only 3 tiles a pass, against 20 MiB and
// 8 tiles at F(4x4): on Zen 5 F(6x6) ran there at 0.7-0.9x the direct convolution's speed and
// F(4x4) at 1.3-1.7x (bench/RESULTS.md, twenty-seventh session), where at 48 channels F(6x6)
// won. A convolution takes the class nearer in log(cin x cout), i.e. in ratio; 384 -> 48 is
// midway and goes with the first (F(6x6) led there at 17x30, 1.52x against 1.24x, and they
// measured alike at 34x60). Two classes are a compromise: 192 -> 192 falls in the second, where
// F(4x4) was 3 % (alone) to 15 % (in the network at 544x960) slower than F(6x6) at 68x120 and
// alike at 34x60, for a gain of about 30 ms on the 384-channel layers at 544x960; a third class
// would cost first use a race and its programs (some 4 s, of the 90 s it is allowed).
struct WinogradClass {
  const char* key;
  int h, w, cin, cout;
};
constexpr WinogradClass kWinogradClasses[] = {{"3x3 s1 c=48", 136, 240, 48, 48},
                                              {"3x3 s1 c=384", 17, 30, 384, 384}};
constexpr int kTuneH = 136, kTuneW = 240, kTuneC = 48;  // the strided pixel tuner's map

const WinogradClass& winograd_class(int cin, int cout) {
  const double log_size = std::log(double(cin) * cout);
  const auto distance = [&](const WinogradClass& c) {
    return std::abs(log_size - std::log(double(c.cin) * c.cout));
  };
  const WinogradClass* best = &kWinogradClasses[0];
  // A later class must be nearer by more than the logs' rounding: the midpoint (384 -> 48) is a
  // tie in exact arithmetic, and it goes to the first class whichever way the logs round.
  for (const WinogradClass& c : kWinogradClasses)
    if (distance(c) < distance(*best) - 1e-9) best = &c;
  return *best;
}

// Alternating runs that settle F(6x6) against F(4x4) and direct after the race (tune_winograd).
constexpr int kWinogradConfirmRounds = 5;

// The tuned 3x3 convolution of class c, direct (m = 0) or Winograd F(m x m, 3x3), compiled,
// input written.
std::unique_ptr<Graph> conv3x3_graph(const std::shared_ptr<Device>& dev, const WinogradClass& c,
                                     int m) {
  auto g = std::make_unique<Graph>(dev);
  Tuning tu = g->tuning();
  tu.conv_winograd = m;
  g->set_tuning(tu);
  std::vector<float> w(size_t(c.cout) * c.cin * 9), b(c.cout), x(size_t(c.h) * c.w * c.cin);
  for (size_t i = 0; i < w.size(); ++i) w[i] = float(int(i * 7 % 13) - 6) * 0.01f;
  for (size_t i = 0; i < x.size(); ++i) x[i] = float(int(i * 5 % 11) - 5) * 0.1f;
  for (int i = 0; i < c.cout; ++i) b[i] = 0.01f * i;
  const TensorId xi = g->input("x", Shape{1, c.h, c.w, c.cin});
  const Conv2dWeights cw = upload_conv2d(*g, "tune", w, b, c.cout, c.cin, 3);
  g->mark_output(conv2d(*g, "tune", xi, cw, 1, 1));
  g->compile();
  g->write(xi, x);
  return g;
}

int tune_winograd(Graph& g, const WinogradClass& c) {
  TuningDb& db = g.device().tuning_db();
  std::lock_guard<std::recursive_mutex> lock(db.measuring());
  if (auto v = db.find("winograd", c.key, g.tuning().heuristic_name("winograd", c.key)))
    return v->value("m", 0);
  // The direct candidate's pixel blocking first, so that its tuner's progress line does not
  // land inside this one's.
  conv_cpu_pixels_choice(g, conv2d_vectors(g.tuning(), c.cout));
  std::vector<int> sizes{0};  // direct first: the heuristic
  for (int m : {6, 4})
    if (winograd_supported(g, c.cin, m)) sizes.push_back(m);
  // F(2x2) only where neither larger tile fits the device: it lost to F(4x4) on every CPU
  // measured (bench/RESULTS.md and kernels/tuning/: the Xeon, the AVX2 EPYC, the Zen 5, there
  // 3.64 against 3.11 ms, and 2.00 for F(6x6)), and each candidate is a program to build on
  // first use.
  if (sizes.size() == 1 && winograd_supported(g, c.cin, 2)) sizes.push_back(2);
  TuningRun run(g, "winograd " + std::string(c.key), sizes.size(),
                "3x3 convolutions (direct or Winograd)");
  if (!run.granted()) return 0;
  std::vector<std::unique_ptr<Graph>> graphs;
  for (int m : sizes) graphs.push_back(conv3x3_graph(g.device_ptr(), c, m));
  std::vector<double> ms = tuner_race_ms(graphs, 5, 5, 0);
  size_t pick = tuner_confirmed_pick(graphs, ms, kTuneMargin);
  // F(6x6) holds 64/36 of F(4x4)'s transformed weights (DAv2S-4: 737 MiB of weights with
  // F(6x6) throughout, 614 with F(4x4)): it has to beat F(4x4) by the margin too, else F(4x4)
  // stands where it beats direct by the margin (and F(6x6) where only it does). The three are
  // first run alternately a few more times, as a pick is against the heuristic: at 48 channels
  // on Zen 5 F(6x6) and F(4x4) measured 4 to 23 % apart from one tune to the next (the race's
  // five runs each), and two of three tunes fell inside the margin.
  const auto f4 = std::find(sizes.begin(), sizes.end(), 4);
  if (sizes[pick] == 6 && f4 != sizes.end()) {
    const size_t i6 = pick, i4 = size_t(f4 - sizes.begin());
    tuner_rerun(graphs, ms, {0, i4, i6}, kWinogradConfirmRounds);
    const bool f6_beats_direct = ms[i6] < kTuneMargin * ms[0];
    const bool f4_beats_direct = ms[i4] < kTuneMargin * ms[0];
    if (f6_beats_direct && (ms[i6] < kTuneMargin * ms[i4] || !f4_beats_direct))
      pick = i6;
    else
      pick = f4_beats_direct ? i4 : 0;
  }
  const double direct_ms = ms[0];
  const int best = sizes[pick];
  const double best_ms = ms[pick];
  const auto name = [](int m) {
    return m ? "F(" + std::to_string(m) + "x" + std::to_string(m) + ",3x3)" : std::string("direct");
  };
  const std::string choice = name(best);
  // Every candidate's time is kept beside the choice (F(6x6) against F(4x4) as well as direct),
  // so that a table entry shows by how much the choice passed the others.
  nlohmann::json all = nlohmann::json::object();
  std::ostringstream others;  // formatted as the other times on the line
  for (size_t i = 0; i < sizes.size(); ++i) {
    all[name(sizes[i])] = ms[i];
    if (i != pick && sizes[i] != 0) others << "; " << name(sizes[i]) << " " << ms[i] << " ms";
  }
  std::ostringstream details;
  details << best_ms << " ms; direct " << direct_ms << " ms" << others.str();
  run.finish(choice, details.str());
  db.store("winograd", c.key,
           {{"m", best},
            {"choice", choice},
            {"ms", best_ms},
            {"heuristic", g.tuning().heuristic_name("winograd", c.key)},
            {"heuristic_ms", direct_ms},
            {"candidates_ms", all}});
  return best;
}

// The pixel-blocking tuner measures the network's first strided convolution: 3x3, stride 2, 48
// channels of a half-resolution map (136 x 240 at 272 x 480) to 96 (the iteration ViTs' first
// patch embedding), with bias; on devices whose rule picks more than one vector for 96 channels
// the output width is the smallest that gives the blocking being tuned. 0: the rule never gives
// it (weights packed under another Tuning), nothing to tune.
int pixel_tune_cout(const Tuning& t, int vectors) {
  for (int cout : {96, 16, 32, 48, 144})
    if (conv2d_vectors(t, cout) == vectors) return cout;
  return 0;
}

// The tuner's graph: the caller's Tuning (style, float width) with only the pixel count forced.
std::unique_ptr<Graph> strided_conv_graph(const std::shared_ptr<Device>& dev, const Tuning& base,
                                          int vectors, int px) {
  auto g = std::make_unique<Graph>(dev);
  Tuning tu = base;
  tu.conv_winograd = 0;
  tu.conv_cpu_pixels[vectors - 1] = px;
  tu.conv_cpu_pixels_forced = true;
  g->set_tuning(tu);
  const int cout = pixel_tune_cout(tu, vectors);
  std::vector<float> w(size_t(cout) * kTuneC * 9), b(cout), x(size_t(kTuneH) * kTuneW * kTuneC);
  for (size_t i = 0; i < w.size(); ++i) w[i] = float(int(i * 7 % 13) - 6) * 0.01f;
  for (size_t i = 0; i < x.size(); ++i) x[i] = float(int(i * 5 % 11) - 5) * 0.1f;
  for (int i = 0; i < cout; ++i) b[i] = 0.01f * i;
  const TensorId xi = g->input("x", Shape{1, kTuneH, kTuneW, kTuneC});
  const Conv2dWeights cw = upload_conv2d(*g, "tune", w, b, cout, kTuneC, 3, 2, 1);
  if (cw.vectors != vectors)
    throw Error("conv2d pixel tuner: packed for " + std::to_string(cw.vectors) +
                " vectors, tuning " + std::to_string(vectors));
  g->mark_output(conv2d(*g, "tune", xi, cw, 2, 1));
  g->compile();
  g->write(xi, x);
  return g;
}

// "6 px x 16": a pixel blocking as the tuner's entries and progress lines name it.
std::string pixels_name(int px, int vectors) {
  return std::to_string(px) + " px x " + std::to_string(16 * vectors);
}

// The stored pixel count for `key` when it is one of the candidates and was measured against
// today's heuristic, else 0.
int stored_pixels(TuningDb& db, const Tuning& tu, const std::string& key,
                  const std::vector<int>& candidates) {
  const auto v = db.find("conv2d", key, tu.heuristic_name("conv2d", key));
  const int px = v ? v->value("px", 0) : 0;
  return std::find(candidates.begin(), candidates.end(), px) != candidates.end() ? px : 0;
}

int tune_conv_pixels(Graph& g, int vectors, const std::string& key) {
  TuningDb& db = g.device().tuning_db();
  std::lock_guard<std::recursive_mutex> lock(db.measuring());
  const std::vector<int> sizes = g.tuning().conv_cpu_pixel_candidates(vectors);
  if (int px = stored_pixels(db, g.tuning(), key, sizes)) return px;  // measured meanwhile
  TuningRun run(g, "conv2d " + key, sizes.size(),
                "the convolutions' pixel blocking (" + std::to_string(16 * vectors) +
                    " channels a work-item)");
  if (!run.granted()) return sizes[0];
  std::vector<std::unique_ptr<Graph>> graphs;
  for (int px : sizes)
    graphs.push_back(strided_conv_graph(g.device_ptr(), g.tuning(), vectors, px));
  std::vector<double> ms = tuner_race_ms(graphs, 5, 5, 0);
  const size_t pick = tuner_confirmed_pick(graphs, ms, kTuneMargin);
  std::ostringstream details;
  details << ms[pick] << " ms; heuristic " << sizes[0] << " " << ms[0] << " ms";
  run.finish(std::to_string(sizes[pick]) + " pixels", details.str());
  db.store("conv2d", key,
           {{"px", sizes[pick]},
            {"vectors", vectors},
            {"choice", pixels_name(sizes[pick], vectors)},
            {"ms", ms[pick]},
            {"heuristic", g.tuning().heuristic_name("conv2d", key)},
            {"heuristic_ms", ms[0]}});
  return sizes[pick];
}

}  // namespace

int conv_cpu_pixels_choice(Graph& g, int vectors) {
  const Tuning& tu = g.tuning();
  const int heuristic = tu.conv_cpu_pixels[std::clamp(vectors, 1, 3) - 1];
  // Measured only where the device itself runs the CPU-style kernels: a test forcing them on a
  // GPU or on the Oclgrind simulator gets the heuristic (simulated, one tuning race would take
  // an hour, and its choice would say nothing of a device that never runs them).
  if (tu.conv_cpu_pixels_forced || tu.conv != KernelStyle::CPU || tune_mode() == TuneMode::Off ||
      g.device().tuning().conv != KernelStyle::CPU || pixel_tune_cout(tu, vectors) == 0)
    return heuristic;
  // Measured on conv2d_cpu (the entry carries conv2d.cl's hash); conv_transpose_cpu runs the same
  // micro-kernel (kernels/common.cl) and takes the same choice.
  const std::string key = "cpu nv=" + std::to_string(vectors);
  // A stored size that is not a candidate (a table from another build) is measured again.
  if (int px =
          stored_pixels(g.device().tuning_db(), tu, key, tu.conv_cpu_pixel_candidates(vectors)))
    return px;
  return tune_conv_pixels(g, vectors, key);
}

int conv3x3_winograd_choice(Graph& g, int cin, int cout) {
  const Tuning& tu = g.tuning();
  if (tu.conv_winograd >= 0) return tu.conv_winograd;  // forced (tests, WAFT_WINOGRAD)
  if (tu.conv != KernelStyle::CPU || tune_mode() == TuneMode::Off) return 0;
  const WinogradClass& c = winograd_class(cin, cout);
  if (auto v =
          g.device().tuning_db().find("winograd", c.key, tu.heuristic_name("winograd", c.key))) {
    const int m = v->value("m", 0);
    if (m == 0 || winograd_size_valid(m)) return m;
  }
  return tune_winograd(g, c);
}

std::string conv3x3_winograd_key(int cin, int cout) {
  return winograd_class(cin, cout).key;
}

namespace {

// The channel-count rule of conv2d_vectors for 32 vector registers.
int wide_vectors(int cout) {
  const int vecs = ceil_div(cout, 16);
  if (vecs <= 3) return vecs;
  // Wider channels: blocks of 2 vectors (x 4 pixels) measured faster on PoCL than 3 (x 4) at
  // 96 and 192 channels; 3 only where it pads less. (Measured when 4 pixels were the
  // heuristic for both; two vectors take 6 now, Tuning::conv_cpu_pixels.)
  const int waste3 = static_cast<int>(round_up(vecs, 3)) - vecs;
  const int waste2 = static_cast<int>(round_up(vecs, 2)) - vecs;
  return waste3 < waste2 ? 3 : 2;
}

}  // namespace

int cpu_conv_vectors(int native_float_width, int cout) {
  return native_float_width < 16 ? 1 : wide_vectors(cout);
}

int conv2d_vectors(const Tuning& t, int cout) {
  return t.conv == KernelStyle::CPU ? cpu_conv_vectors(t.native_float_width, cout)
                                    : wide_vectors(cout);
}

int conv2d_ldw(int cout) {
  return static_cast<int>(round_up(cout, 16 * wide_vectors(cout)));
}

int conv2d_out_size(int in, int k, int stride, int pad) {
  if (k < 1 || stride < 1 || pad < 0 || in + 2 * pad < k)
    throw Error("conv2d: kernel " + std::to_string(k) + " stride " + std::to_string(stride) +
                " pad " + std::to_string(pad) + " does not fit an input of " + std::to_string(in));
  return (in + 2 * pad - k) / stride + 1;
}

std::vector<float> pack_conv2d_weight(const std::vector<float>& w, int cout, int cin, int k,
                                      int vectors) {
  const size_t taps = static_cast<size_t>(k) * k;
  if (w.size() != static_cast<size_t>(cout) * cin * taps)
    throw Error("pack_conv2d_weight: " + std::to_string(w.size()) + " values for [" +
                std::to_string(cout) + ", " + std::to_string(cin) + ", " + std::to_string(k) +
                ", " + std::to_string(k) + "]");
  if (vectors < 1 || vectors > 3 || conv2d_ldw(cout) % (16 * vectors))
    throw Error("pack_conv2d_weight: " + std::to_string(vectors) +
                " channel vectors do not tile the packed width for cout=" + std::to_string(cout));
  const size_t ldw = conv2d_ldw(cout), bw = 16 * size_t(vectors), rows = taps * cin;
  std::vector<float> p(rows * ldw, 0.f);
  for (int o = 0; o < cout; ++o)
    for (int i = 0; i < cin; ++i)
      for (size_t t = 0; t < taps; ++t) {
        const size_t r = t * cin + i;  // reduction index (ky*k + kx)*cin + ci
        p[((o / bw) * rows + r) * bw + o % bw] = w[(static_cast<size_t>(o) * cin + i) * taps + t];
      }
  return p;
}

std::vector<float> pack_conv2d_channel_vector(const std::vector<float>& v, int cout) {
  if (v.size() != static_cast<size_t>(cout))
    throw Error("pack_conv2d_channel_vector: " + std::to_string(v.size()) + " values for " +
                std::to_string(cout) + " channels");
  std::vector<float> p(conv2d_ldw(cout), 0.f);
  std::copy(v.begin(), v.end(), p.begin());
  return p;
}

Conv2dWeights upload_conv2d(Graph& g, const std::string& name, const std::vector<float>& w,
                            const std::vector<float>& bias, int cout, int cin, int k, int stride,
                            int pad) {
  if (cout < 1 || cin < 1 || k < 1)
    throw Error("upload_conv2d '" + name + "': bad sizes cout=" + std::to_string(cout) +
                " cin=" + std::to_string(cin) + " k=" + std::to_string(k));
  Conv2dWeights cw;
  cw.cout = cout;
  cw.cin = cin;
  cw.k = k;
  cw.vectors = conv2d_vectors(g.tuning(), cout);
  // A 3x3 convolution known to be strided or padded otherwise never takes the Winograd kernel:
  // no transformed weights (dead memory) and no tuner run for its class.
  const bool may_winograd = k == 3 && (stride == 0 || stride == 1) && (pad < 0 || pad == 1);
  const int wm = may_winograd ? conv3x3_winograd_choice(g, cin, cout) : 0;
  const bool winograd = wm != 0 && winograd_supported(g, cin, wm);
  if (winograd) cw.winograd = upload_winograd_weight(g, name, w, cout, cin, wm);
  // A convolution known to be stride 1, pad 1 needs only the transformed weights (4x the direct
  // ones at m = 4: keeping both would cost a third more device memory for DAv2S-4).
  if (!(winograd && stride == 1 && pad == 1))
    cw.w = g.constant(name + ".weight",
                      Shape{1, conv2d_ldw(cout) / (16 * cw.vectors), k * k * cin, 16 * cw.vectors},
                      pack_conv2d_weight(w, cout, cin, k, cw.vectors));
  if (!bias.empty())
    cw.bias = g.constant(name + ".bias", Shape{1, 1, 1, conv2d_ldw(cout)},
                         pack_conv2d_channel_vector(bias, cout));
  cw.zeros = g.constant(name + ".zeros", Shape{1, 1, 1, cin}, std::vector<float>(cin, 0.f));
  return cw;
}

void conv2d_into(Graph& g, const std::string& name, TensorId x, int x_offset,
                 const Conv2dWeights& w, int stride, int pad, TensorId out, int out_offset,
                 const ConvEpilogue& e) {
  const Shape xs = g.shape(x), os = g.shape(out);
  const int K = w.k, Cin = w.cin, Cout = w.cout;
  require(x != out, "conv2d", name, "input and output are the same tensor");
  require(x_offset >= 0 && x_offset + Cin <= xs.c, "conv2d", name,
          "input channels [" + std::to_string(x_offset) + ", " + std::to_string(x_offset + Cin) +
              ") exceed " + xs.str());
  require(stride >= 1 && pad >= 0 && xs.h + 2 * pad >= K && xs.w + 2 * pad >= K, "conv2d", name,
          "kernel " + std::to_string(K) + " stride " + std::to_string(stride) + " pad " +
              std::to_string(pad) + " does not fit input " + xs.str());
  const int Ho = conv2d_out_size(xs.h, K, stride, pad), Wo = conv2d_out_size(xs.w, K, stride, pad);
  require(os.n == xs.n && os.h == Ho && os.w == Wo, "conv2d", name,
          "output " + os.str() + " should be [" + std::to_string(xs.n) + "," + std::to_string(Ho) +
              "," + std::to_string(Wo) + ",*] for input " + xs.str());
  require(out_offset >= 0 && out_offset + Cout <= os.c, "conv2d", name,
          "output channels [" + std::to_string(out_offset) + ", " +
              std::to_string(out_offset + Cout) + ") exceed " + os.str());
  const int ldw = conv2d_ldw(Cout);
  if (w.w != kNoTensor) {  // absent when only the Winograd weights were uploaded (checked below)
    const Shape ws = g.shape(w.w);
    require(ws.w == K * K * Cin && ws.h * ws.c == ldw && ws.c == 16 * w.vectors, "conv2d", name,
            "weight tensor " + ws.str() + " is not packed for cout=" + std::to_string(Cout) +
                ", cin=" + std::to_string(Cin) + ", k=" + std::to_string(K) + " in panels of " +
                std::to_string(16 * w.vectors));
  }
  require(w.zeros != kNoTensor && g.shape(w.zeros).numel() >= static_cast<size_t>(Cin), "conv2d",
          name, "weights lack their zero row (use upload_conv2d)");
  int ldr = 0;
  if (e.residual != kNoTensor) {
    const Shape rs = g.shape(e.residual);
    require(rs.n == os.n && rs.h == Ho && rs.w == Wo && e.residual_offset >= 0 &&
                e.residual_offset + Cout <= rs.c,
            "conv2d", name,
            "residual " + rs.str() + " (offset " + std::to_string(e.residual_offset) +
                ") does not match the output " + os.str());
    require(e.residual != x, "conv2d", name, "the residual may not be the input");
    ldr = rs.c;
  }
  const Tuning& t = g.tuning();
  if (w.winograd != kNoTensor && K == 3 && stride == 1 && pad == 1 && t.conv == KernelStyle::CPU)
    return winograd_conv3x3_into(g, name, x, x_offset, w, out, out_offset, e);
  require(w.w != kNoTensor, "conv2d", name,
          "the weights were uploaded for a stride-1 pad-1 Winograd convolution only (stride " +
              std::to_string(stride) + ", pad " + std::to_string(pad) + " asked)");
  const bool tiled = t.conv == KernelStyle::Tiled;
  const int nv = w.vectors, px = conv_cpu_pixels_choice(g, nv);  // the heuristic when tiled
  NodeDesc node;
  node.name = name;
  node.family = "conv2d";
  node.options = epilogue_options(act_bit(e.act)) + " -DNV=" + std::to_string(nv) +
                 " -DPX=" + std::to_string(px);
  const TensorId dummy = w.w;  // a valid buffer for operands the variant never reads
  const bool in_place = e.residual == out;
  const int epi = epilogue_flags(w.bias != kNoTensor, false, e.residual != kNoTensor, e.act);
  node.args = {Arg::integer(xs.n),
               Arg::integer(xs.h),
               Arg::integer(xs.w),
               Arg::integer(Cin),
               Arg::integer(Ho),
               Arg::integer(Wo),
               Arg::integer(Cout),
               Arg::integer(K),
               Arg::integer(stride),
               Arg::integer(pad),
               Arg::in(x),
               Arg::integer(x_offset),
               Arg::integer(xs.c),
               Arg::in(w.w),
               Arg::integer(ldw),
               Arg::in(w.bias != kNoTensor ? w.bias : dummy),
               Arg::in(w.zeros),
               Arg::in(e.residual != kNoTensor ? e.residual : dummy),
               Arg::integer(e.residual_offset),
               Arg::integer(ldr),
               in_place ? Arg::inout(out) : Arg::out(out),
               Arg::integer(out_offset),
               Arg::integer(os.c),
               Arg::integer(epi)};
  node.variant = "epi=" + std::to_string(epi);
  const size_t M = static_cast<size_t>(xs.n) * Ho * Wo;
  if (tiled) {
    const std::string misfit = tiled_gemm_misfit(t, g.device().info());
    require(misfit.empty(), "conv2d", name, misfit);
    const int threads = (t.gemm_tn / t.gemm_wn) * (t.gemm_tm / t.gemm_wm);
    require(threads % t.gemm_tk == 0 && t.gemm_tm % (threads / t.gemm_tk) == 0, "conv2d", name,
            "tile TM=" + std::to_string(t.gemm_tm) + " TK=" + std::to_string(t.gemm_tk) +
                " does not split over " + std::to_string(threads) + " work-items");
    node.kernel = "conv2d_tiled";
    node.options += " -DTM=" + std::to_string(t.gemm_tm) + " -DTN=" + std::to_string(t.gemm_tn) +
                    " -DTK=" + std::to_string(t.gemm_tk) + " -DWM=" + std::to_string(t.gemm_wm) +
                    " -DWN=" + std::to_string(t.gemm_wn);
    node.local = {size_t(t.gemm_tn / t.gemm_wn), size_t(t.gemm_tm / t.gemm_wm)};
    node.global = {size_t(ceil_div(Cout, t.gemm_tn)) * node.local[0],
                   (M + t.gemm_tm - 1) / t.gemm_tm * node.local[1]};
  } else {
    node.kernel = "conv2d_cpu";
    // Pixel blocks innermost: neighbouring work-items share the weight columns (cache) and
    // overlapping input rows. Fixed local sizes (PoCL compiles one function per local size).
    const size_t xblocks = size_t(ceil_div(Wo, px));
    const size_t cblocks = size_t(ceil_div(Cout, 16 * nv));
    const size_t rows = size_t(xs.n) * Ho;
    node.local = {kConvCpuGroup, 1, 1};
    node.global = {round_up(xblocks, kConvCpuGroup), cblocks, rows};
  }
  allow_residual_in_place(g, node, e.residual, e.residual_offset, out, out_offset);
  node.flops = 2.0 * M * Cout * Cin * K * K;
  node.fused_ops = (w.bias != kNoTensor) + (e.act != Act::None) + (e.residual != kNoTensor);
  node.fused_bytes = node.fused_ops * 2.0 * M * Cout * g.storage_bytes();
  g.add_node(std::move(node));
}

TensorId conv2d(Graph& g, const std::string& name, TensorId x, const Conv2dWeights& w, int stride,
                int pad, const ConvEpilogue& e) {
  const Shape xs = g.shape(x);
  const Shape s{xs.n, conv2d_out_size(xs.h, w.k, stride, pad),
                conv2d_out_size(xs.w, w.k, stride, pad), w.cout};
  const TensorId y = g.tensor(name, s);
  conv2d_into(g, name, x, 0, w, stride, pad, y, 0, e);
  return y;
}

}  // namespace waft::ops
