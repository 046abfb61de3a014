#include "host/ops/conv_transpose.hpp"

#include <algorithm>

#include "host/ops/conv2d.hpp"

namespace waft::ops {

int conv_transpose_ldt(int cout) {
  return conv2d_ldw(cout);
}

std::vector<float> pack_conv_transpose_weight(const std::vector<float>& w, int cin, int cout, int k,
                                              int vectors) {
  const size_t subs = static_cast<size_t>(k) * k;
  if (w.size() != static_cast<size_t>(cin) * cout * subs)
    throw Error("pack_conv_transpose_weight: " + std::to_string(w.size()) + " values for [" +
                std::to_string(cin) + ", " + std::to_string(cout) + ", " + std::to_string(k) +
                ", " + std::to_string(k) + "]");
  if (vectors < 1 || vectors > 3 || conv_transpose_ldt(cout) % (16 * vectors))
    throw Error("pack_conv_transpose_weight: " + std::to_string(vectors) +
                " channel vectors do not tile the packed width for cout=" + std::to_string(cout));
  const size_t ldt = conv_transpose_ldt(cout), bw = 16 * size_t(vectors);
  std::vector<float> p(cin * subs * ldt, 0.f);
  for (int i = 0; i < cin; ++i)
    for (int o = 0; o < cout; ++o)
      for (size_t s = 0; s < subs; ++s) {
        const size_t j = s * ldt + o;  // column of the [cin, k*k*ldt] matrix
        p[((j / bw) * cin + i) * bw + j % bw] = w[(static_cast<size_t>(i) * cout + o) * subs + s];
      }
  return p;
}

ConvTransposeWeights upload_conv_transpose(Graph& g, const std::string& name,
                                           const std::vector<float>& w,
                                           const std::vector<float>& bias, int cin, int cout,
                                           int k) {
  if (cout < 1 || cin < 1 || k < 1)
    throw Error("upload_conv_transpose '" + name + "': bad sizes cin=" + std::to_string(cin) +
                " cout=" + std::to_string(cout) + " k=" + std::to_string(k));
  ConvTransposeWeights tw;
  tw.cin = cin;
  tw.cout = cout;
  tw.k = k;
  tw.vectors = conv2d_vectors(g.tuning(), cout);
  const int ldt = conv_transpose_ldt(cout);
  tw.w =
      g.constant(name + ".weight", Shape{1, k * k * ldt / (16 * tw.vectors), cin, 16 * tw.vectors},
                 pack_conv_transpose_weight(w, cin, cout, k, tw.vectors));
  if (!bias.empty())
    tw.bias =
        g.constant(name + ".bias", Shape{1, 1, 1, ldt}, pack_conv2d_channel_vector(bias, cout));
  return tw;
}

void conv_transpose_into(Graph& g, const std::string& name, TensorId x, int x_offset,
                         const ConvTransposeWeights& w, TensorId out, int out_offset, Act act) {
  const Shape xs = g.shape(x), os = g.shape(out);
  const int K = w.k, Cin = w.cin, Cout = w.cout;
  require(x != out, "conv_transpose", name, "input and output are the same tensor");
  require(x_offset >= 0 && x_offset + Cin <= xs.c, "conv_transpose", name,
          "input channels [" + std::to_string(x_offset) + ", " + std::to_string(x_offset + Cin) +
              ") exceed " + xs.str());
  require(os.n == xs.n && os.h == xs.h * K && os.w == xs.w * K, "conv_transpose", name,
          "output " + os.str() + " should be [" + std::to_string(xs.n) + "," +
              std::to_string(xs.h * K) + "," + std::to_string(xs.w * K) + ",*] for input " +
              xs.str() + " and k=" + std::to_string(K));
  require(out_offset >= 0 && out_offset + Cout <= os.c, "conv_transpose", name,
          "output channels [" + std::to_string(out_offset) + ", " +
              std::to_string(out_offset + Cout) + ") exceed " + os.str());
  const int ldt = conv_transpose_ldt(Cout);
  const Shape ws = g.shape(w.w);
  require(ws.w == Cin && ws.h * ws.c == K * K * ldt && ws.c == 16 * w.vectors, "conv_transpose",
          name,
          "weight tensor " + ws.str() + " is not packed for cin=" + std::to_string(Cin) +
              ", cout=" + std::to_string(Cout) + ", k=" + std::to_string(K) + " in panels of " +
              std::to_string(16 * w.vectors));
  const Tuning& t = g.tuning();
  // The pixel blocking tuned on conv2d_cpu: the same micro-kernel (kernels/common.cl).
  const int nv = w.vectors, px = conv_cpu_pixels_choice(g, nv);  // the heuristic when tiled
  const int M = static_cast<int>(xs.pixels());
  NodeDesc node;
  node.name = name;
  node.family = "conv_transpose";
  node.options = "-DHAS_BIAS=" + std::to_string(w.bias != kNoTensor) +
                 " -DACT=" + std::to_string(static_cast<int>(act)) + " -DNV=" + std::to_string(nv) +
                 " -DPX=" + std::to_string(px);
  node.args = {
      Arg::integer(M),   Arg::integer(xs.h),       Arg::integer(xs.w),
      Arg::integer(Cin), Arg::integer(Cout),       Arg::integer(K),
      Arg::in(x),        Arg::integer(x_offset),   Arg::integer(xs.c),
      Arg::in(w.w),      Arg::integer(ldt),        Arg::in(w.bias != kNoTensor ? w.bias : w.w),
      Arg::out(out),     Arg::integer(out_offset), Arg::integer(os.c)};
  if (t.conv == KernelStyle::Tiled) {
    const std::string misfit = tiled_gemm_misfit(t, g.device().info());
    require(misfit.empty(), "conv_transpose", name, misfit);
    node.kernel = "conv_transpose_tiled";
    node.options += " -DTM=" + std::to_string(t.gemm_tm) + " -DTN=" + std::to_string(t.gemm_tn) +
                    " -DTK=" + std::to_string(t.gemm_tk) + " -DWM=" + std::to_string(t.gemm_wm) +
                    " -DWN=" + std::to_string(t.gemm_wn);
    node.local = {size_t(t.gemm_tn / t.gemm_wn), size_t(t.gemm_tm / t.gemm_wm)};
    node.global = {size_t(ceil_div(K * K * ldt, t.gemm_tn)) * node.local[0],
                   size_t(ceil_div(M, t.gemm_tm)) * node.local[1]};
  } else {
    node.kernel = "conv_transpose_cpu";
    // Pixel blocks innermost: neighbouring work-items share one block of weight columns.
    const size_t pblocks = size_t(ceil_div(M, px));
    const size_t cblocks = size_t(K) * K * ceil_div(Cout, 16 * nv);
    node.local = {kConvCpuGroup, 1};
    node.global = {round_up(pblocks, kConvCpuGroup), cblocks};
  }
  node.flops = 2.0 * M * Cin * K * K * Cout;
  node.fused_ops = (w.bias != kNoTensor) + (act != Act::None);
  node.fused_bytes = node.fused_ops * 2.0 * M * K * K * Cout * g.storage_bytes();
  g.add_node(std::move(node));
}

TensorId conv_transpose(Graph& g, const std::string& name, TensorId x,
                        const ConvTransposeWeights& w, Act act) {
  const Shape xs = g.shape(x);
  const TensorId y = g.tensor(name, Shape{xs.n, xs.h * w.k, xs.w * w.k, w.cout});
  conv_transpose_into(g, name, x, 0, w, y, 0, act);
  return y;
}

}  // namespace waft::ops
