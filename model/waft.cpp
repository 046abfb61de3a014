#include "model/waft.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "host/ops/attention.hpp"
#include "host/ops/channels.hpp"
#include "host/ops/conv2d.hpp"
#include "host/ops/conv_transpose.hpp"
#include "host/ops/convex_upsample.hpp"
#include "host/ops/eltwise.hpp"
#include "host/ops/gemm.hpp"
#include "host/ops/image.hpp"
#include "host/ops/instancenorm.hpp"
#include "host/ops/layernorm.hpp"
#include "host/ops/layout.hpp"
#include "host/ops/resize.hpp"
#include "host/ops/softmax.hpp"
#include "host/ops/upconv.hpp"
#include "host/ops/warp.hpp"
#include "host/parallel.hpp"

namespace waft {

namespace {

constexpr float kLayerNormEps = 1e-6f;     // DINOv2 and timm blocks
constexpr float kInstanceNormEps = 1e-5f;  // nn.InstanceNorm2d default

std::string dims_str(const std::vector<int64_t>& d) {
  HostTensor t;
  t.shape = d;
  return t.shape_str();
}

}  // namespace

HostModel load_host_model(const std::string& path, const LoadOptions& options) {
  LoadedWeights w = load_weights(path);
  std::optional<YamlConfig> yaml;
  if (!options.config_path.empty()) yaml = read_yaml_config(options.config_path);
  HostModel m;
  m.format = w.format;
  m.lora_alpha = resolve_lora_alpha(yaml ? &*yaml : nullptr, options.overrides, w.metadata);
  try {
    m.lora = merge_lora(w.tensors, m.lora_alpha);
  } catch (const Error& e) {
    throw Error(path + ": " + e.what());
  }
  try {
    m.config = resolve_config(w.tensors, yaml ? &*yaml : nullptr, options.overrides, w.metadata,
                              m.lora.rank);
  } catch (const Error& e) {
    throw Error(path + ": " + e.what());
  }
  // The tensors must hold finite numbers: a NaN in a weight gives a silently wrong disparity.
  for (const auto& [name, t] : w.tensors)
    for (float v : t.data)
      if (!std::isfinite(v)) throw Error(path + ": tensor '" + name + "' holds NaN or Inf");
  m.weights = std::make_shared<const TensorMap>(std::move(w.tensors));
  return m;
}

std::shared_ptr<WaftModel> WaftModel::load(std::shared_ptr<Device> device, const std::string& path,
                                           const LoadOptions& options) {
  HostModel m = load_host_model(path, options);
  return std::make_shared<WaftModel>(std::move(device), std::move(m.weights), std::move(m.config));
}

WaftModel::WaftModel(std::shared_ptr<Device> device, TensorMap merged, ModelConfig config)
    : WaftModel(std::move(device), std::make_shared<const TensorMap>(std::move(merged)),
                std::move(config)) {}

WaftModel::WaftModel(std::shared_ptr<Device> device, std::shared_ptr<const TensorMap> merged,
                     ModelConfig config)
    : device_(std::move(device)), weights_(std::move(merged)), config_(std::move(config)) {}

void WaftModel::set_storage(DType storage) {
  if (storage != storage_ && constants_->bytes() > 0)
    throw Error("the model's storage type is set before its first graph (its weights are " +
                std::string(dtype_name(storage_)) + " on the device already)");
  storage_ = storage;
}

GraphOptions WaftModel::graph_options(bool profile) const {
  GraphOptions go;
  go.profile = profile;
  go.constants = constants_;
  go.storage = storage_;
  return go;
}

const HostTensor& WaftModel::weight(const std::string& name,
                                    const std::vector<int64_t>& dims) const {
  auto it = weights_->find(name);
  if (it == weights_->end()) throw Error("checkpoint is missing tensor '" + name + "'");
  if (it->second.data.empty() && it->second.numel() != 0)
    throw Error("tensor '" + name + "' has dtype " + it->second.dtype + ", expected float");
  if (!dims.empty() && it->second.shape != dims)
    throw Error("tensor '" + name + "' has shape " + it->second.shape_str() + ", expected " +
                dims_str(dims));
  return it->second;
}

// Builds the graph of one input size from the weights, layer by layer as MODEL.md describes.
class WaftBuilder {
 public:
  WaftBuilder(WaftGraph& out, WaftModel& m) : o_(out), m_(m), g_(out.graph_), c_(m.config()) {}

  void build();

 private:
  // --- weights --------------------------------------------------------------------------
  const std::vector<float>& values(const std::string& n, const std::vector<int64_t>& d = {}) {
    return m_.weight(n, d).data;
  }
  int64_t dim0(const std::string& n) { return m_.weight(n).shape.at(0); }
  // A Linear or 1x1 Conv2d: weight [out, in] or [out, in, 1, 1], bias [out].
  static void require_linear(const std::string& p, const HostTensor& w, int in, int out) {
    if (w.numel() != size_t(in) * out || w.shape.at(0) != out)
      throw Error("tensor '" + p + ".weight' has shape " + w.shape_str() + ", expected (" +
                  std::to_string(out) + ", " + std::to_string(in) + "[, 1, 1])");
  }
  // `act`: the activation the layer applies after its bias (ops::LinearWeights::act).
  ops::LinearWeights linear_w(const std::string& p, int in, int out, bool bias = true,
                              ops::Act act = ops::Act::None) {
    const HostTensor& w = m_.weight(p + ".weight");
    require_linear(p, w, in, out);
    return ops::upload_linear(
        g_, p, w.data, bias ? values(p + ".bias", {out}) : std::vector<float>{}, out, in, act);
  }
  // The linear map `outer` (in_o -> out) after the linear map `inner` (in_i -> n, with bias) on
  // outer's first n input columns, as one map from in_i + in_o - n inputs (two in a row, nothing
  // between): W = [Wo_a Wi | Wo_b], b = bo + Wo_a bi (Wo_a: outer's columns [0, n)), summed in
  // double at load time and uploaded as `name`.
  ops::LinearWeights composed_linear(const std::string& name, const std::string& outer, int in_o,
                                     int out, const std::string& inner, int in_i, int n,
                                     ops::Act act = ops::Act::None) {
    const HostTensor &wo = m_.weight(outer + ".weight"), &wi = m_.weight(inner + ".weight");
    require_linear(outer, wo, in_o, out);
    require_linear(inner, wi, in_i, n);
    if (n > in_o)
      throw Error(inner + ": " + std::to_string(n) + " outputs, more than " + outer + "'s " +
                  std::to_string(in_o) + " inputs");
    const std::vector<float>&bo = values(outer + ".bias", {out}),
          &bi = values(inner + ".bias", {n});
    const int in = in_i + in_o - n;
    return ops::upload_linear(
        g_, name,
        [&](std::vector<float>& wv, std::vector<float>& bv) {
          wv.assign(size_t(out) * in, 0.f);
          bv.assign(out, 0.f);
          // Output rows are disjoint: spread over threads.
          parallel_for(out, [&](int o) {
            std::vector<double> row(in_i, 0.0);
            const float* r = &wo.data[size_t(o) * in_o];
            double b = bo[o];
            for (int m = 0; m < n; ++m) {
              const float* wm = &wi.data[size_t(m) * in_i];
              for (int j = 0; j < in_i; ++j) row[j] += double(r[m]) * wm[j];
              b += double(r[m]) * bi[m];
            }
            float* w = &wv[size_t(o) * in];
            for (int j = 0; j < in_i; ++j) w[j] = static_cast<float>(row[j]);
            std::copy(r + n, r + in_o, w + in_i);
            bv[o] = static_cast<float>(b);
          });
        },
        true, out, in, act);
  }
  // stride and pad of the convolution the weights are for (0 / -1: not said).
  ops::Conv2dWeights conv_w(const std::string& p, int cin, int cout, int k, bool bias = true,
                            int stride = 0, int pad = -1) {
    return ops::upload_conv2d(g_, p, values(p + ".weight", {cout, cin, k, k}),
                              bias ? values(p + ".bias", {cout}) : std::vector<float>{}, cout, cin,
                              k, stride, pad);
  }
  // Layer-scale factors: float whatever the storage (GEMM's `scale`, kernels/gemm.cl).
  TensorId layer_scale_vector(const std::string& n, int c) {
    return g_.constant(n, Shape{1, 1, 1, ops::gemm_ldb(c)},
                       ops::pack_channel_vector(values(n, {c}), c), DType::F32);
  }
  ops::LayerNormWeights ln_w(const std::string& p, int c) {
    return ops::upload_layer_norm(g_, p, values(p + ".weight", {c}), values(p + ".bias", {c}));
  }

  // --- layers ---------------------------------------------------------------------------
  void stage(const std::string& s) {
    stage_ = s;
    o_.stage_names_.push_back(s);
  }
  void mark_stages() {
    while (o_.stages_.size() < g_.nodes().size()) o_.stages_.push_back(stage_);
  }
  void name(const std::string& n, TensorId t) {
    o_.named_[n] = t;
    if (o_.options_.keep_intermediates) g_.mark_output(t);
  }

  // timm Mlp with 1x1 convolutions: fc2(GELU(fc1(x))). With `pre`, input channels [0, pre_c)
  // of x have yet to go through that 1x1 conv (pre_c -> pre_c, with bias), composed into fc1.
  TensorId mlp(const std::string& p, TensorId x, TensorId out = kNoTensor, int out_offset = 0,
               const std::string& pre = "", int pre_c = 0) {
    const int in = g_.shape(x).c;
    const int hid = static_cast<int>(dim0(p + ".fc1.weight"));
    const int outc = static_cast<int>(dim0(p + ".fc2.weight"));
    const TensorId h =
        ops::linear(g_, p + ".fc1", x,
                    pre.empty() ? linear_w(p + ".fc1", in, hid, true, ops::Act::Gelu)
                                : composed_linear(p + ".fc1+" + pre, p + ".fc1", in, hid, pre,
                                                  pre_c, pre_c, ops::Act::Gelu));
    const auto w2 = linear_w(p + ".fc2", hid, outc);
    if (out == kNoTensor) return ops::linear(g_, p + ".fc2", h, w2);
    ops::gemm_into(g_, p + ".fc2", h, 0, w2, out, out_offset);
    return out;
  }

  // resconv: IN -> SiLU -> conv3x3(s) -> IN -> SiLU -> conv3x3 + skip(x) (+ extra).
  // With `into`, the block's output is written to channels [into_offset, into_offset + cout) of
  // that tensor (a concatenation), which is returned.
  TensorId resconv(const std::string& p, TensorId x, int cout, int stride,
                   TensorId extra = kNoTensor, TensorId into = kNoTensor, int into_offset = 0) {
    const int cin = g_.shape(x).c;
    const TensorId a = ops::instance_norm(g_, p + ".in0", x, kInstanceNormEps, ops::Act::Silu);
    const TensorId b = ops::conv2d(g_, p + ".conv.2", a,
                                   conv_w(p + ".conv.2", cin, cout, 3, true, stride, 1), stride, 1);
    const TensorId c = ops::instance_norm(g_, p + ".in3", b, kInstanceNormEps, ops::Act::Silu);
    TensorId skip = x;
    if (cin != cout || stride != 1)
      skip =
          ops::conv2d(g_, p + ".skip_conv", x, conv_w(p + ".skip_conv", cin, cout, 1), stride, 0);
    if (extra != kNoTensor) skip = ops::add(g_, p + ".skip_plus", skip, extra);
    ops::ConvEpilogue e;
    e.residual = skip;
    const auto w5 = conv_w(p + ".conv.5", cout, cout, 3, true, 1, 1);
    if (into == kNoTensor) return ops::conv2d(g_, p + ".conv.5", c, w5, 1, 1, e);
    ops::conv2d_into(g_, p + ".conv.5", c, 0, w5, 1, 1, into, into_offset, e);
    return into;
  }

  // A pre-norm ViT block on tokens [N, ., ., dim]; layer-scale when the encoder has it.
  TensorId vit_block(const std::string& p, TensorId x, int dim, bool layer_scale) {
    const int hid = static_cast<int>(dim0(p + ".mlp.fc1.weight"));
    const TensorId n1 =
        ops::layer_norm(g_, p + ".norm1", x, ln_w(p + ".norm1", dim), kLayerNormEps);
    const TensorId att =
        ops::qkv_attention(g_, p + ".attn", n1, linear_w(p + ".attn.qkv", dim, 3 * dim));
    ops::GemmEpilogue e1;
    e1.residual = x;
    if (layer_scale) e1.scale = layer_scale_vector(p + ".ls1.gamma", dim);
    const TensorId x1 =
        ops::linear(g_, p + ".attn.proj", att, linear_w(p + ".attn.proj", dim, dim), e1);
    const TensorId n2 =
        ops::layer_norm(g_, p + ".norm2", x1, ln_w(p + ".norm2", dim), kLayerNormEps);
    const TensorId h = ops::linear(g_, p + ".mlp.fc1", n2,
                                   linear_w(p + ".mlp.fc1", dim, hid, true, ops::Act::Gelu));
    ops::GemmEpilogue e2;
    e2.residual = x1;
    if (layer_scale) e2.scale = layer_scale_vector(p + ".ls2.gamma", dim);
    return ops::linear(g_, p + ".mlp.fc2", h, linear_w(p + ".mlp.fc2", hid, dim), e2);
  }

  // ProjFeats(lvl = -3): per level a 1x1 conv, then a transposed conv (k = s = 8, 4, 2) or, at
  // the last level, a 1x1 conv. Its output at one level: the 1x1 projection x, and the resize
  // layer still to apply, by name: a transposed convolution with kernel = stride = k (k = 1:
  // none, the coarsest level's 1x1 resize conv is composed into its projection).
  struct ProjLevel {
    TensorId x = kNoTensor;
    int k = 1;
    std::string resize;
  };
  std::vector<ProjLevel> proj_feats(const std::string& p, const std::vector<TensorId>& feats,
                                    const std::vector<int>& out_c) {
    std::vector<ProjLevel> out;
    const int levels = static_cast<int>(feats.size());
    for (int i = 0; i < levels; ++i) {
      const std::string pi = p + ".projects." + std::to_string(i);
      const std::string ri = p + ".resize_layers." + std::to_string(i);
      const int oc = out_c[i], in = g_.shape(feats[i]).c, k = 1 << (levels - 1 - i);
      if (k == 1) {
        // The coarsest level's 1x1 projection and 1x1 resize conv, two linear maps in a row,
        // as one: W = Wr Wp, b = Wr bp + br.
        const auto w = composed_linear(pi + "+resize", ri, oc, oc, pi, in, oc);
        out.push_back({ops::linear(g_, pi, feats[i], w), 1, ""});
        continue;
      }
      const TensorId x = ops::linear(g_, pi, feats[i], linear_w(pi, in, oc));
      out.push_back({x, k, ri});
    }
    return out;
  }

  // UpsampleFeats: 3x3 scratch convs to F channels, then fusion from coarse to fine. The
  // resize layers of ProjFeats come first: on CPU-style devices each transposed convolution and
  // the scratch conv after it run as one map (ops::upconv3x3: nothing between them; an output
  // pixel reads 1, 2 or 4 tokens, 1.56 on average at k = 8, 2.25 at 4, 4 at 2).
  // With out_conv_to_consumer, the finest level's output is written to `out` before its 1x1
  // out_conv, which the consumer composes into its own first linear layer.
  TensorId upsample_feats(const std::string& p, const std::vector<ProjLevel>& maps, int F,
                          TensorId out = kNoTensor, int out_offset = 0,
                          bool out_conv_to_consumer = false) {
    const int levels = static_cast<int>(maps.size());
    std::vector<TensorId> s(levels);
    for (int i = 0; i < levels; ++i) {
      const std::string si = p + ".scratch." + std::to_string(i);
      const ProjLevel& m = maps[i];
      const std::string& ri = m.resize;
      const int oc = g_.shape(m.x).c;
      if (m.k > 1 && g_.tuning().conv == KernelStyle::CPU) {
        const auto w = ops::upload_upconv3x3(g_, si, values(ri + ".weight", {oc, oc, m.k, m.k}),
                                             values(ri + ".bias", {oc}),
                                             values(si + ".weight", {F, oc, 3, 3}), oc, oc, F, m.k);
        s[i] = ops::upconv3x3(g_, si, m.x, w);
        continue;
      }
      TensorId r = m.x;  // k = 1: the resize conv is in the projection already
      if (m.k > 1) {
        const auto w =
            ops::upload_conv_transpose(g_, ri, values(ri + ".weight", {oc, oc, m.k, m.k}),
                                       values(ri + ".bias", {oc}), oc, oc, m.k);
        r = ops::conv_transpose(g_, ri, m.x, w);
      }
      s[i] = ops::conv2d(g_, si, r, conv_w(si, oc, F, 3, false, 1, 1), 1, 1);
    }
    TensorId y = kNoTensor;
    for (int i = levels - 1; i >= 0; --i) {
      const std::string ri = p + ".refine." + std::to_string(i);
      TensorId t = s[i];
      if (y != kNoTensor) {
        const Shape si = g_.shape(s[i]);
        const TensorId up = ops::resize_bilinear(g_, ri + ".up", y, si.h, si.w);
        t = resconv(ri + ".resConfUnit1", up, F, 1, s[i]);  // lateral + RCU1(top-down)
      }
      if (i == 0 && out_conv_to_consumer) {
        if (out == kNoTensor) throw Error(p + ": the out_conv left to a consumer needs an output");
        resconv(ri + ".resConfUnit2", t, F, 1, kNoTensor, out, out_offset);
        return out;
      }
      t = resconv(ri + ".resConfUnit2", t, F, 1);
      // The block's resize to its own size is an identity (align_corners=True).
      const auto w = linear_w(ri + ".out_conv", F, F);
      if (i == 0 && out != kNoTensor) {
        ops::gemm_into(g_, ri + ".out_conv", t, 0, w, out, out_offset);
        y = out;
      } else {
        y = ops::linear(g_, ri + ".out_conv", t, w);
      }
    }
    return y;
  }

  // VitIter on a half-resolution map inp [1, Hh, Wh, Cin] -> [1, Hh, Wh, Cin].
  TensorId vit_iter(const std::string& p, TensorId inp, const VitShape& v,
                    const std::vector<int>& out_c) {
    const Shape is = g_.shape(inp);
    const TensorId x0 = mlp(p + ".init", inp);
    TensorId t = x0;
    const int stages = static_cast<int>(out_c.size()) - 1;
    for (int s = 0; s < stages; ++s)
      t = resconv(p + ".patch_embed." + std::to_string(s), t, out_c[s + 1], 2);
    // [1, h, w, dim] is already the token sequence (row-major tokens, channels last).
    std::vector<TensorId> feats;
    for (int b = 0; b < v.depth; ++b) {
      t = vit_block(p + ".blks." + std::to_string(b), t, v.dim, false);
      for (int tap : v.taps)
        if (tap == b) feats.push_back(t);
    }
    const auto maps = proj_feats(p + ".proj", feats, out_c);
    // final_mlp(cat[dpt, res, inp]): the DPT output and the high-resolution branch write
    // straight into their channel ranges of the concatenation. The DPT's last 1x1 out_conv is
    // composed into final_mlp's fc1 (a c0 x c0 GEMM over the half-resolution map fewer).
    const int c0 = out_c[0];
    const TensorId cat = g_.tensor(p + ".final_in", Shape{is.n, is.h, is.w, 2 * c0 + is.c});
    upsample_feats(p + ".upsample", maps, c0, cat, 0, true);
    TensorId r = x0;
    for (int k = 0; k < c_.res_layers; ++k) {
      const std::string rk = p + ".res_convs." + std::to_string(k);
      if (k + 1 < c_.res_layers)
        r = resconv(rk, r, c0, 1);
      else
        resconv(rk, r, c0, 1, kNoTensor, cat, c0);
    }
    if (c_.res_layers == 0) ops::copy_channels(g_, p + ".res_x", x0, {}, cat, c0);
    ops::copy_channels(g_, p + ".inp", inp, {}, cat, 2 * c0);
    return mlp(p + ".final_mlp", cat, kNoTensor, 0, p + ".upsample.refine.0.out_conv", c0);
  }

  WaftGraph& o_;
  WaftModel& m_;
  Graph& g_;
  const ModelConfig& c_;
  std::string stage_ = "input";
};

void WaftBuilder::build() {
  const int H = o_.height_, W = o_.width_;
  const ops::Padding pad = ops::pad_to_multiple(H, W, 16);
  const int Hp = pad.padded_h(H), Wp = pad.padded_w(W);
  const int h = Hp / 16, w = Wp / 16, Hh = Hp / 2, Wh = Wp / 2;
  const int D = c_.encoder.dim, F = c_.hidden, T = 1 + h * w;
  const std::string enc = "encoder.encoder";

  // 1. Normalise and pad both images into one batch of 2 (left, right).
  stage("encoder");
  o_.left_ = g_.input("left", Shape{1, H, W, 3});
  o_.right_ = g_.input("right", Shape{1, H, W, 3});
  const TensorId imgs = g_.tensor("images", Shape{2, Hp, Wp, 3});
  ops::normalize_pad_into(g_, "normalize.left", o_.left_, pad, imgs, 0, 2);
  ops::normalize_pad_into(g_, "normalize.right", o_.right_, pad, imgs, 1, 2);

  // 2. DINOv2: resize to the 14-pixel grid, patchify (LoRA merged), tokens + positional embedding.
  const TensorId r14 = ops::resize_bilinear(g_, "resize14", imgs, 14 * h, 14 * w);
  name("enc_input", imgs);
  name("dino_input", r14);
  const auto pw = conv_w(enc + ".patch_embed.proj", 3, D, c_.patch);
  const TensorId patches = ops::conv2d(g_, enc + ".patch_embed", r14, pw, c_.patch, 0);
  const HostTensor& pos =
      m_.weight(enc + ".pos_embed", {1, int64_t(c_.pos_grid) * c_.pos_grid + 1, D});
  const TensorId pos_all =
      g_.constant(enc + ".pos_embed", Shape{1, 1, 1 + c_.pos_grid * c_.pos_grid, D}, pos.data);
  const TensorId pos_t = g_.tensor("pos_embed", Shape{1, 1, T, D});
  ops::copy3d(g_, "pos_embed.cls", pos_all, {0, 0, D}, pos_t, {0, 0, D}, 1, 1, D);
  if (h == c_.pos_grid && w == c_.pos_grid) {
    ops::copy3d(g_, "pos_embed.grid", pos_all, {D, 0, D}, pos_t, {D, 0, D}, 1, h * w, D);
  } else {
    // The official code passes a scale factor ((h + 0.1)/37, (w + 0.1)/37): PyTorch then takes
    // the source coordinate from that factor, not from the size ratio.
    ops::resize_bicubic_into(g_, "pos_embed.grid", pos_all, pos_t,
                             ops::pos_embed_ratio(h, c_.pos_grid),
                             ops::pos_embed_ratio(w, c_.pos_grid),
                             ops::PixelGrid{c_.pos_grid, c_.pos_grid, 1}, ops::PixelGrid{h, w, 1});
  }
  name("pos_embed", pos_t);
  const TensorId cls =
      g_.constant(enc + ".cls_token", Shape{1, 1, 1, D}, values(enc + ".cls_token", {1, 1, D}));
  TensorId x = ops::assemble_tokens(g_, "tokens", cls, patches, pos_t);
  std::vector<TensorId> fm_feats, hid_feats;
  const auto final_norm = ln_w(enc + ".norm", D);
  for (int b = 0; b < c_.encoder.depth; ++b) {
    x = vit_block(enc + ".blocks." + std::to_string(b), x, D, c_.layer_scale);
    for (size_t i = 0; i < c_.encoder.taps.size(); ++i) {
      if (c_.encoder.taps[i] != b) continue;
      const std::string tn = "enc_feat" + std::to_string(i);
      const TensorId n = ops::layer_norm(g_, tn + ".norm", x, final_norm, kLayerNormEps);
      // Drop the class token: per image [h, w, D], and both images side by side [h, w, 2D]
      // (left channels first) for the hidden branch.
      const TensorId fm = g_.tensor(tn, Shape{2, h, w, D});
      ops::copy3d(g_, tn + ".tokens", n, {D, T * D, D}, fm, {0, h * w * D, D}, 2, h * w, D);
      const TensorId hid = g_.tensor(tn + ".pair", Shape{1, h, w, 2 * D});
      ops::copy3d(g_, tn + ".pair", n, {D, T * D, D}, hid, {0, D, 2 * D}, 2, h * w, D);
      name(tn, fm);
      if (o_.options_.keep_intermediates) {
        // The normed class tokens (unused by WAFT; kept for comparison with the references).
        const TensorId cls_n = g_.tensor("enc_cls" + std::to_string(i), Shape{2, 1, 1, D});
        ops::copy3d(g_, "enc_cls" + std::to_string(i), n, {0, T * D, D}, cls_n, {0, D, D}, 2, 1, D);
        name("enc_cls" + std::to_string(i), cls_n);
      }
      fm_feats.push_back(fm);
      hid_feats.push_back(hid);
    }
  }
  if (fm_feats.size() != 4) throw Error("encoder taps do not give four feature maps");

  // 3. The two DPT branches: fmap (per image) and hidden (the pair on channels).
  const TensorId fmap = upsample_feats("encoder.fmap_upsample",
                                       proj_feats("encoder.fmap_proj", fm_feats, c_.out_c), F);
  const size_t image_bytes = size_t(Hh) * Wh * F * g_.storage_bytes();
  const TensorId fmap1 = g_.view("fmap1", fmap, Shape{1, Hh, Wh, F}, 0);
  const TensorId fmap2 = g_.view("fmap2", fmap, Shape{1, Hh, Wh, F}, image_bytes);
  TensorId net = upsample_feats("encoder.hidden_upsample",
                                proj_feats("encoder.hidden_proj", hid_feats, c_.out_c), F);
  name("fmap1", fmap1);
  name("fmap2", fmap2);
  name("net", net);
  mark_stages();

  TensorId d = kNoTensor;
  if (o_.options_.disp_init) {
    // Warm start, as the official forward's disp_init: zero-padded like the images, resized by
    // 0.5 (bilinear, align_corners=True) and halved, in place of the classification estimate.
    stage("warm start");
    if (c_.iters < 1) throw Error("a warm start (disp_init) needs at least one iteration");
    o_.disp_init_ = g_.input("disp_init", Shape{1, H, W, 1});
    const TensorId padded = ops::zero_pad(g_, "disp_init.pad", o_.disp_init_, pad);
    const TensorId half = ops::resize_bilinear(g_, "disp_init.half", padded, Hh, Wh);
    d = ops::unary(g_, "disp_init.scale", half, ops::Act::None, 0.5f * o_.options_.disp_init_scale,
                   0.f);
    name("disp_init_half", d);
    mark_stages();
  } else {
    // 4. Classification step.
    stage("classification");
    const TensorId prop_in = g_.tensor("prop_in", Shape{1, Hh, Wh, 2 * F});
    ops::copy3d(g_, "prop_in", fmap, {0, Hh * Wh * F, F}, prop_in, {0, F, 2 * F}, 2, Hh * Wh, F);
    const TensorId prop_proj = mlp("prop_proj", prop_in);
    name("prop_proj_out", prop_proj);
    const TensorId prop_hidden = vit_iter("prop_decoder", prop_proj, c_.prop, c_.prop_out_c);
    name("prop_hidden", prop_hidden);
    const TensorId prop_mask = mlp("prop_mask_head", prop_hidden);
    const TensorId bins = mlp("prop_bins_head", prop_hidden);
    name("prop_mask_raw", prop_mask);
    name("prop_bins_logits", bins);
    // The full-resolution logits (bins x H x W: 85 MB at 544x960) are read only when asked for
    // or when there is no iteration (the disparity is then their soft-argmax): otherwise their
    // convex upsampling and crop, some 13 ms at 544x960 on 2 Zen 3 cores, went unread.
    if (o_.options_.read_init_logits || c_.iters == 0) {
      const TensorId init_up = ops::convex_upsample(g_, "init.up", bins, prop_mask, {0.25f, 1.f});
      o_.init_ = ops::unpad(g_, "init", init_up, pad);
      if (o_.options_.read_init_logits) g_.mark_output(o_.init_);
    }
    d = ops::soft_argmax(g_, "disp_soft_argmax", bins,
                         ops::soft_argmax_step(c_.max_disp / 2, c_.bins));
    name("disp_soft_argmax", d);
    mark_stages();
  }

  // 5. Regression steps (shared weights); net carries over.
  for (int t = 0; t < c_.iters; ++t) {
    const std::string it = "iter" + std::to_string(t);
    stage("iteration " + std::to_string(t + 1));
    const TensorId din = g_.tensor(it + ".delta_in", Shape{1, Hh, Wh, 3 * F + 1});
    ops::copy_channels(g_, it + ".fmap1", fmap1, {}, din, 0);
    ops::disp_warp_into(g_, it + ".warp", fmap2, d, din, F);
    ops::copy_channels(g_, it + ".net", net, {}, din, 2 * F);
    ops::copy_channels(g_, it + ".disp", d, {}, din, 3 * F);
    name(it + "_disp_in", d);
    if (o_.options_.keep_intermediates)
      name(it + "_warped_fmap2", ops::slice_channels(g_, it + "_warped_fmap2", din, F, F));
    const TensorId net_proj = mlp("delta_proj", din);
    name(it + "_net_proj", net_proj);
    net = vit_iter("delta_decoder", net_proj, c_.delta, c_.delta_out_c);
    name(it + "_net", net);
    const TensorId info = mlp("delta_dist_head", net);
    const TensorId delta = mlp("delta_disp_head", net);
    const TensorId mask = mlp("delta_mask_head", net);
    name(it + "_info", info);
    name(it + "_delta_disp", delta);
    name(it + "_mask_raw", mask);
    d = ops::add(g_, it + ".disp", d, delta);
    // ConvexUp(2d, mask) and ConvexUp(info, mask): one launch, the mask's softmaxes once.
    const Shape low = g_.shape(d);
    const TensorId disp_up = g_.tensor(it + ".disp_up", Shape{1, 2 * low.h, 2 * low.w, 1});
    const TensorId info_up =
        g_.tensor(it + ".info_up", Shape{1, 2 * low.h, 2 * low.w, g_.shape(info).c});
    ops::convex_upsample_shared(g_, it + ".up", mask, 0, 0.25f,
                                {{d, {}, disp_up, 0, 2.f}, {info, {}, info_up, 0, 1.f}});
    o_.iter_disp_.push_back(ops::unpad(g_, "delta_disp_preds_" + std::to_string(t), disp_up, pad));
    o_.iter_info_.push_back(ops::unpad(g_, "delta_info_preds_" + std::to_string(t), info_up, pad));
    // Uncertainty: the weight of the first mixture component, softmax over info[0:2].
    o_.iter_unc_.push_back(
        ops::softmax_pick(g_, "uncertainty_" + std::to_string(t), o_.iter_info_.back(), {0, 2}, 0));
    g_.mark_output(o_.iter_disp_.back());
    g_.mark_output(o_.iter_info_.back());
    g_.mark_output(o_.iter_unc_.back());
    mark_stages();
  }

  // 6. Outputs.
  stage("output");
  if (c_.iters > 0) {
    o_.disparity_ = o_.iter_disp_.back();
    o_.uncertainty_ = o_.iter_unc_.back();
  } else {
    o_.disparity_ =
        ops::soft_argmax(g_, "disp_pred", o_.init_, ops::soft_argmax_step(c_.max_disp, c_.bins));
    g_.mark_output(o_.disparity_);
  }
  mark_stages();
}

WaftGraph::WaftGraph(WaftModel& model, int height, int width, WaftGraphOptions options)
    : model_(model),
      options_(options),
      height_(height),
      width_(width),
      graph_(model.device(), model.graph_options(options.profile)) {
  if (height < 1 || width < 1)
    throw Error("input size " + std::to_string(height) + "x" + std::to_string(width) + " is empty");
  if (options.disp_init && options.read_init_logits)
    throw Error("a warm-started graph has no classification logits to read");
  WaftBuilder(*this, model).build();
  // First node of each iteration, for run_anytime's segments (found once, not per run).
  const int T = static_cast<int>(iter_disp_.size());
  iteration_begin_.assign(T + 1, stages_.size());
  for (size_t i = stages_.size(); i-- > 0;)
    for (int t = 0; t < T; ++t)
      if (stages_[i] == "iteration " + std::to_string(t + 1)) iteration_begin_[t] = i;
  if (options.compile) graph_.compile();
}

std::vector<std::pair<std::string, double>> WaftGraph::stage_timings() const {
  // Every stage in build order, also one without kernels (the output stage when T > 0).
  std::vector<std::pair<std::string, double>> out;
  for (const std::string& s : stage_names_) out.emplace_back(s, 0.0);
  const auto nodes = graph_.node_timings();
  for (size_t i = 0; i < nodes.size() && i < stages_.size(); ++i)
    for (auto& [name, ms] : out)
      if (name == stages_[i]) ms += nodes[i].ms;
  return out;
}

WaftOutputs WaftGraph::run_anytime(const std::vector<float>& left, const std::vector<float>& right,
                                   const std::vector<float>* disp_init, const AnytimeOptions& o) {
  const int T = static_cast<int>(iter_disp_.size());
  if (T == 0) return run(left, right, disp_init);
  const auto clock = o.clock_ms ? o.clock_ms : [] {
    return std::chrono::duration<double, std::milli>(
               std::chrono::steady_clock::now().time_since_epoch())
        .count();
  };
  const std::vector<size_t>& begin = iteration_begin_;
  graph_.write(left_, left);
  graph_.write(right_, right);
  if ((disp_init != nullptr) != (disp_init_ != kNoTensor))
    throw Error(disp_init_ != kNoTensor ? "this graph was built for a warm start: give disp_init"
                                        : "this graph was built without a warm start");
  if (disp_init) graph_.write(disp_init_, *disp_init);
  const double t0 = clock();
  graph_.enqueue(0, begin[0]);
  graph_.finish();  // so that the first iteration's time is its own
  WaftOutputs out;
  out.height = height_;
  out.width = width_;
  double iteration_ms = last_iteration_ms_;
  int done = 0;
  for (int t = 0; t < T; ++t) {
    const double start = clock();
    if (t > 0 && !next_iteration_fits(start - t0, iteration_ms, o.budget_ms)) break;
    graph_.enqueue(begin[t], t + 1 < T ? begin[t + 1] : graph_.nodes().size());
    std::vector<float> d = graph_.read(iter_disp_[t]);  // waits for the iteration
    iteration_ms = clock() - start;
    done = t + 1;
    out.iter_disparity.push_back(d);
    const bool more = !o.on_iteration || o.on_iteration(t, out.iter_disparity.back());
    if (!more) break;
  }
  last_iteration_ms_ = iteration_ms;
  out.iterations = done;
  for (int t = 0; t < done; ++t) out.iter_info.push_back(graph_.read(iter_info_[t]));
  for (int t = 0; t < done; ++t) out.iter_uncertainty.push_back(graph_.read(iter_unc_[t]));
  out.disparity = out.iter_disparity.back();
  out.uncertainty = out.iter_uncertainty.back();
  return out;
}

TensorId WaftGraph::intermediate(const std::string& name) const {
  auto it = named_.find(name);
  return it == named_.end() ? kNoTensor : it->second;
}

WaftOutputs WaftGraph::run(const std::vector<float>& left, const std::vector<float>& right,
                           const std::vector<float>* disp_init) {
  const size_t n = size_t(height_) * width_ * 3;
  if (left.size() != n || right.size() != n)
    throw Error("images must be " + std::to_string(height_) + "x" + std::to_string(width_) +
                " RGB for this graph");
  graph_.write(left_, left);
  graph_.write(right_, right);
  if ((disp_init != nullptr) != (disp_init_ != kNoTensor))
    throw Error(disp_init_ != kNoTensor ? "this graph was built for a warm start: give disp_init"
                                        : "this graph was built without a warm start");
  if (disp_init) graph_.write(disp_init_, *disp_init);
  graph_.run();
  WaftOutputs out;
  out.height = height_;
  out.width = width_;
  out.disparity = graph_.read(disparity_);
  if (uncertainty_ != kNoTensor) out.uncertainty = graph_.read(uncertainty_);
  for (TensorId t : iter_disp_) out.iter_disparity.push_back(graph_.read(t));
  for (TensorId t : iter_info_) out.iter_info.push_back(graph_.read(t));
  for (TensorId t : iter_unc_) out.iter_uncertainty.push_back(graph_.read(t));
  out.iterations = static_cast<int>(iter_disp_.size());
  if (options_.read_init_logits) out.init_logits = graph_.read(init_);
  return out;
}

}  // namespace waft
