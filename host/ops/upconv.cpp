#include "host/ops/upconv.hpp"

#include <Eigen/Core>
#include <algorithm>

#include "host/ops/channels.hpp"
#include "host/parallel.hpp"

namespace waft::ops {

namespace {

constexpr int kSlots = 4;      // token offsets per sub-position: 1, 2 or 4 used
constexpr size_t kGroup = 16;  // work-items a group (consecutive ones share E's block)

int blocks16(int c) {
  return ceil_div(c, 16);
}

// floor(a / s) for s > 0.
int floor_div(int a, int s) {
  return a >= 0 ? a / s : -((-a + s - 1) / s);
}

int slot_of(const std::vector<int>& offsets, int o) {
  return static_cast<int>(std::find(offsets.begin(), offsets.end(), o) - offsets.begin());
}

// Tokens per work-item (the GEMM micro-kernel's rows): as Winograd's runs, 8 with AVX-512's 32
// registers, 6 with AVX2's 16 (6 float16 accumulators are 12 of them).
int upconv_rows(const Tuning& t) {
  return t.native_float_width >= 16 ? 8 : 6;
}

}  // namespace

std::vector<int> upconv_offsets(int i, int s) {
  if (i == 0) return {-1, 0};
  if (i == s - 1) return {0, 1};
  return {0};
}

void compose_upconv3x3(const std::vector<float>& wt, const std::vector<float>& bt,
                       const std::vector<float>& w3, int cin, int mid, int cout, int s,
                       std::vector<float>& e, std::vector<float>& bias) {
  if (s < 2 || cin < 1 || mid < 1 || cout < 1 || wt.size() != size_t(cin) * mid * s * s ||
      w3.size() != size_t(cout) * mid * 9 || (!bt.empty() && bt.size() != size_t(mid)))
    throw Error("compose_upconv3x3: " + std::to_string(wt.size()) + " / " +
                std::to_string(bt.size()) + " / " + std::to_string(w3.size()) +
                " values for cin=" + std::to_string(cin) + ", mid=" + std::to_string(mid) +
                ", cout=" + std::to_string(cout) + ", s=" + std::to_string(s));
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  using ConstMap = Eigen::Map<const RowMajor>;
  const int nb = blocks16(cout), f16 = 16 * nb;
  // w3 as [dy][dx] of o x f matrices and wt as [i'][j'] of c x o ones (row-major, double).
  std::vector<double> w3t(size_t(9) * mid * cout), wtt(size_t(s) * s * cin * mid);
  for (int f = 0; f < cout; ++f)
    for (int o = 0; o < mid; ++o)
      for (int k = 0; k < 9; ++k)
        w3t[(size_t(k) * mid + o) * cout + f] = w3[(size_t(f) * mid + o) * 9 + k];
  for (int c = 0; c < cin; ++c)
    for (int o = 0; o < mid; ++o)
      for (int q = 0; q < s * s; ++q)
        wtt[(size_t(q) * cin + c) * mid + o] = wt[(size_t(c) * mid + o) * s * s + q];
  e.assign(size_t(s) * s * kSlots * nb * cin * 16, 0.f);
  bias.assign(size_t(s) * s * kSlots * f16, 0.f);
  // One sub-position (i, j): 9 products of c x o by o x f (Eigen's blocked GEMM), each added to
  // the slot of the token its neighbour lies in. Sub-positions write disjoint parts of e and
  // bias, so they are spread over threads; this was the bulk of a first graph build (0.13 GFLOP
  // in double a layer at DAv2S-4's widths, 12 layers).
  auto compose_position = [&](int i, int j) {
    const std::vector<int> oys = upconv_offsets(i, s), oxs = upconv_offsets(j, s);
    RowMajor acc[kSlots];
    Eigen::RowVectorXd bacc[kSlots];
    for (int slot = 0; slot < kSlots; ++slot) {
      acc[slot] = RowMajor::Zero(cin, cout);
      bacc[slot] = Eigen::RowVectorXd::Zero(cout);
    }
    const Eigen::Map<const Eigen::RowVectorXf> btv(bt.data(), Eigen::Index(bt.size()));
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const int oy = floor_div(i + dy, s), ox = floor_div(j + dx, s);
        const int slot = slot_of(oys, oy) * 2 + slot_of(oxs, ox);
        const int ii = i + dy - s * oy, jj = j + dx - s * ox;
        const ConstMap w3k(&w3t[size_t((dy + 1) * 3 + dx + 1) * mid * cout], mid, cout);
        const ConstMap wq(&wtt[size_t(ii * s + jj) * cin * mid], cin, mid);
        acc[slot].noalias() += wq * w3k;
        if (!bt.empty()) bacc[slot].noalias() += btv.cast<double>() * w3k;
      }
    const size_t sp = size_t(i) * s + j;
    for (int slot = 0; slot < kSlots; ++slot) {
      if (slot / 2 >= int(oys.size()) || slot % 2 >= int(oxs.size())) continue;
      for (int c = 0; c < cin; ++c)
        for (int f = 0; f < cout; ++f)
          e[(((sp * kSlots + slot) * nb + f / 16) * cin + c) * 16 + f % 16] =
              static_cast<float>(acc[slot](c, f));
      for (int f = 0; f < cout; ++f)
        bias[(sp * kSlots + slot) * f16 + f] = static_cast<float>(bacc[slot](f));
    }
  };
  parallel_for(s * s, [&](int p) { compose_position(p / s, p % s); });
}

UpConvWeights upload_upconv3x3(Graph& g, const std::string& name, const std::vector<float>& wt,
                               const std::vector<float>& bt, const std::vector<float>& w3, int cin,
                               int mid, int cout, int s) {
  require(s >= 2 && cin >= 1 && mid >= 1 && cout >= 1, "upconv3x3", name,
          "bad sizes cin=" + std::to_string(cin) + " mid=" + std::to_string(mid) +
              " cout=" + std::to_string(cout) + " s=" + std::to_string(s));
  UpConvWeights w;
  w.cin = cin;
  w.mid = mid;
  w.cout = cout;
  w.s = s;
  const int nb = blocks16(cout);
  // E and the bias are made together; whichever the pool lacks triggers the composition.
  std::vector<float> e, bias;
  auto compose = [&] {
    if (e.empty()) compose_upconv3x3(wt, bt, w3, cin, mid, cout, s, e, bias);
  };
  w.e = g.constant(
      name + ".upconv", Shape{s * s, kSlots * nb, cin, 16},
      [&] {
        compose();
        return e;
      },
      DType::F32);
  w.bias = g.constant(
      name + ".upconv_bias", Shape{s * s, kSlots, 1, 16 * nb},
      [&] {
        compose();
        return bias;
      },
      DType::F32);
  w.zeros = g.constant(name + ".upconv_zeros", Shape{1, 1, 1, cin}, std::vector<float>(cin, 0.f));
  return w;
}

TensorId upconv3x3(Graph& g, const std::string& name, TensorId u, const UpConvWeights& w) {
  const Shape us = g.shape(u);
  require(us.c == w.cin, "upconv3x3", name,
          "input " + us.str() + " should have " + std::to_string(w.cin) + " channels");
  require(g.tuning().conv == KernelStyle::CPU, "upconv3x3", name,
          "the fused kernel is CPU-style only (GPU-style graphs run the two convolutions)");
  const TensorId y = g.tensor(name, Shape{us.n, us.h * w.s, us.w * w.s, w.cout});
  require_int_range(g.shape(y).numel(), "upconv3x3", name);
  const int rm = upconv_rows(g.tuning()), nb = blocks16(w.cout);
  const int xblocks = ceil_div(us.w, rm);
  const int total = w.s * w.s * nb * xblocks;
  NodeDesc node;
  node.name = name;
  node.family = "upconv";
  node.kernel = "upconv3x3_cpu";
  node.options = "-DRM=" + std::to_string(rm);
  node.args = {Arg::integer(us.n),   Arg::integer(us.h),  Arg::integer(us.w),  Arg::integer(w.cin),
               Arg::integer(w.cout), Arg::integer(w.s),   Arg::integer(total), Arg::in(u),
               Arg::in_f32(w.e),     Arg::in_f32(w.bias), Arg::in(w.zeros),    Arg::out(y)};
  node.local = {kGroup, 1};
  node.global = {round_up(size_t(total), kGroup), size_t(us.n) * us.h};
  // Counted as the two convolutions it replaces (as Winograd counts the direct convolution), so
  // that the network's FLOP count stays the official graph's and GFLOP/s compare with theirs;
  // it computes 2 cin cout a pixel per token read (1.6 tokens a pixel on average at s = 8).
  const double pixels = double(g.shape(y).pixels());
  node.flops = 2.0 * pixels * w.cin * w.mid + 2.0 * pixels * 9.0 * w.mid * w.cout;
  // The transposed convolution's output map, never written or read again.
  node.fused_ops = 1;
  node.fused_bytes = 2.0 * pixels * w.mid * g.storage_bytes();
  g.add_node(std::move(node));
  return y;
}

}  // namespace waft::ops
