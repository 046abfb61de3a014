#include "model/arch.hpp"

#include <algorithm>
#include <cmath>
#include <random>

#include "host/error.hpp"

namespace waft {

namespace {

class Maker {
 public:
  Maker(uint32_t seed, bool values) : rng_(seed), values_(values) {}

  // kind: 'w' uniform +-1/sqrt(fan_in) (fan_in = numel / dim0), 'b' small uniform, '1' ones,
  // '0' zeros, 'n' normal(0, 0.02).
  void add(const std::string& name, std::vector<int64_t> shape, char kind) {
    HostTensor t;
    t.shape = std::move(shape);
    t.dtype = "F32";
    if (values_) {
      t.data.resize(t.numel());
      const double fan_in = double(t.numel()) / double(std::max<int64_t>(1, t.shape[0]));
      const double bound = kind == 'w' ? 1.0 / std::sqrt(fan_in) : 0.02;
      std::uniform_real_distribution<float> u(-float(bound), float(bound));
      std::normal_distribution<float> nd(0.f, 0.02f);
      for (float& v : t.data)
        v = kind == '1' ? 1.f : kind == '0' ? 0.f : kind == 'n' ? nd(rng_) : u(rng_);
    }
    out[name] = std::move(t);
  }
  void linear(const std::string& p, int64_t out_c, int64_t in_c, bool conv1x1 = true) {
    if (conv1x1)
      add(p + ".weight", {out_c, in_c, 1, 1}, 'w');
    else
      add(p + ".weight", {out_c, in_c}, 'w');
    add(p + ".bias", {out_c}, 'b');
  }
  void conv(const std::string& p, int64_t out_c, int64_t in_c, int64_t k, bool bias = true) {
    add(p + ".weight", {out_c, in_c, k, k}, 'w');
    if (bias) add(p + ".bias", {out_c}, 'b');
  }
  void norm(const std::string& p, int64_t c) {
    add(p + ".weight", {c}, '1');
    add(p + ".bias", {c}, '0');
  }
  void resconv(const std::string& p, int64_t in_c, int64_t out_c, int stride) {
    conv(p + ".conv.2", out_c, in_c, 3);
    conv(p + ".conv.5", out_c, out_c, 3);
    if (in_c != out_c || stride != 1) conv(p + ".skip_conv", out_c, in_c, 1);
  }
  void mlp(const std::string& p, int64_t in_c, int64_t hid, int64_t out_c) {
    linear(p + ".fc1", hid, in_c);
    linear(p + ".fc2", out_c, hid);
  }
  void block(const std::string& p, int64_t d, bool layer_scale) {
    norm(p + ".norm1", d);
    linear(p + ".attn.qkv", 3 * d, d, false);
    linear(p + ".attn.proj", d, d, false);
    if (layer_scale) add(p + ".ls1.gamma", {d}, '1');
    norm(p + ".norm2", d);
    linear(p + ".mlp.fc1", 4 * d, d, false);
    linear(p + ".mlp.fc2", d, 4 * d, false);
    if (layer_scale) add(p + ".ls2.gamma", {d}, '1');
  }
  void proj_feats(const std::string& p, int64_t in_c, const std::vector<int64_t>& oc) {
    const int levels = static_cast<int>(oc.size());
    for (int i = 0; i < levels; ++i) {
      linear(p + ".projects." + std::to_string(i), oc[i], in_c);
      const int64_t k = int64_t(1) << (levels - 1 - i);
      // ConvTranspose2d weights are [in, out, k, k]; the 1x1 conv of the last level [out, in].
      conv(p + ".resize_layers." + std::to_string(i), oc[i], oc[i], k);
    }
  }
  void upsample_feats(const std::string& p, int64_t f, const std::vector<int64_t>& oc) {
    for (size_t i = 0; i < oc.size(); ++i)
      conv(p + ".scratch." + std::to_string(i), f, oc[i], 3, false);
    for (size_t i = 0; i < oc.size(); ++i) {
      const std::string r = p + ".refine." + std::to_string(i);
      linear(r + ".out_conv", f, f);
      resconv(r + ".resConfUnit1", f, f, 1);
      resconv(r + ".resConfUnit2", f, f, 1);
    }
  }
  TensorMap out;

 private:
  std::mt19937 rng_;
  bool values_;
};

std::vector<int64_t> widths(int64_t dim, int levels) {
  std::vector<int64_t> w;
  for (int i = 0; i < levels; ++i) w.push_back(dim >> (levels - 1 - i));
  return w;
}

}  // namespace

std::vector<std::string> official_arch_names() {
  return {"dav2s-4", "dav2b-4", "dav2l-5"};
}

ArchSpec official_arch(const std::string& name) {
  std::string n = name;
  std::transform(n.begin(), n.end(), n.begin(), [](unsigned char c) { return std::tolower(c); });
  ArchSpec a;
  if (n == "dav2s-4") {
    a.name = "DAv2S-4";
  } else if (n == "dav2b-4") {
    a.name = "DAv2B-4";
    a.enc_dim = 768;
  } else if (n == "dav2l-5") {
    a.name = "DAv2L-5";
    a.enc_dim = 1024;
    a.enc_depth = 24;
    a.iters = 4;
  } else {
    throw Error("unknown architecture '" + name + "' (known: dav2s-4, dav2b-4, dav2l-5)");
  }
  return a;
}

TensorMap random_weights(const ArchSpec& a, uint32_t seed, bool values) {
  Maker m(seed, values);
  const int64_t D = a.enc_dim, F = D / 8;
  const std::string e = "encoder.encoder";
  m.add(e + ".cls_token", {1, 1, D}, 'n');
  m.add(e + ".pos_embed", {1, int64_t(a.pos_grid) * a.pos_grid + 1, D}, 'n');
  m.add(e + ".mask_token", {1, D}, '0');
  m.conv(e + ".patch_embed.proj", D, 3, a.patch);
  for (int b = 0; b < a.enc_depth; ++b) m.block(e + ".blocks." + std::to_string(b), D, true);
  m.norm(e + ".norm", D);
  const auto oc = widths(D, 4);
  m.proj_feats("encoder.fmap_proj", D, oc);
  m.upsample_feats("encoder.fmap_upsample", F, oc);
  m.proj_feats("encoder.hidden_proj", 2 * D, oc);
  m.upsample_feats("encoder.hidden_upsample", F, oc);
  int stages = 0;
  while ((1 << stages) < a.iter_patch) ++stages;
  const auto ioc = widths(a.iter_dim, stages + 1);
  for (const std::string p : {"prop_decoder", "delta_decoder"}) {
    for (int b = 0; b < a.iter_depth; ++b)
      m.block(p + ".blks." + std::to_string(b), a.iter_dim, false);
    m.mlp(p + ".init", F, F, ioc[0]);
    for (int s = 0; s < stages; ++s)
      m.resconv(p + ".patch_embed." + std::to_string(s), ioc[s], ioc[s + 1], 2);
    for (int k = 0; k < a.res_layers; ++k)
      m.resconv(p + ".res_convs." + std::to_string(k), ioc[0], ioc[0], 1);
    m.proj_feats(p + ".proj", a.iter_dim, ioc);
    m.upsample_feats(p + ".upsample", ioc[0], ioc);
    m.mlp(p + ".final_mlp", 2 * ioc[0] + F, F, F);
  }
  m.mlp("prop_proj", 2 * F, F, F);
  m.mlp("delta_proj", 3 * F + 1, F, F);
  m.mlp("delta_mask_head", F, F, 36);
  m.mlp("delta_dist_head", F, F, 4);
  m.mlp("delta_disp_head", F, F, 1);
  m.mlp("prop_mask_head", F, F, 36);
  m.mlp("prop_bins_head", F, F, a.bins);
  return std::move(m.out);
}

TensorMap official_checkpoint(const ArchSpec& a, uint32_t seed, int rank,
                              std::vector<std::string>* order, bool values) {
  TensorMap merged = random_weights(a, seed, values);
  TensorMap out;
  std::mt19937 rng(seed + 1);
  std::normal_distribution<float> nd(0.f, 0.02f);
  const std::string enc = "encoder.encoder.";
  const std::string wrap = "encoder.encoder.base_model.model.";
  auto lora_target = [](const std::string& module) {
    auto ends = [&](const std::string& s) {
      return module.size() >= s.size() &&
             module.compare(module.size() - s.size(), s.size(), s) == 0;
    };
    return ends(".qkv") || ends(".proj");  // peft: name == target or endswith "." + target
  };
  for (auto& [name, t] : merged) {
    std::string n = name;
    if (n.rfind(enc, 0) == 0) {
      const std::string rest = n.substr(enc.size());
      const auto dot = rest.rfind('.');
      const std::string module = rest.substr(0, dot), leaf = rest.substr(dot + 1);
      if (lora_target("." + module) && (leaf == "weight" || leaf == "bias")) {
        n = wrap + module + ".base_layer." + leaf;
        if (leaf == "weight") {
          // A: (r, in[, kh, kw]), B: (out, r[, 1, 1]), as peft shapes them.
          HostTensor A, B;
          A.dtype = B.dtype = "F32";
          A.shape = t.shape;
          A.shape[0] = rank;
          B.shape = {t.shape[0], rank};
          if (t.shape.size() == 4) B.shape = {t.shape[0], rank, 1, 1};
          if (values) {
            A.data.resize(A.numel());
            B.data.resize(B.numel());
            for (float& v : A.data) v = nd(rng);
            for (float& v : B.data) v = nd(rng);
          }
          out[wrap + module + ".lora_A.default.weight"] = std::move(A);
          out[wrap + module + ".lora_B.default.weight"] = std::move(B);
        }
      } else {
        n = wrap + rest;
      }
    }
    out[n] = std::move(t);
  }
  if (order) {
    // Sorted by name: the order of a state dict does not matter to any loader.
    order->clear();
    for (const auto& [k, v] : out) order->push_back(k);
  }
  return out;
}

std::map<std::string, std::string> arch_metadata(const ArchSpec& a) {
  return {{"max_disp", std::to_string(a.max_disp)},
          {"iters", std::to_string(a.iters)},
          {"bins", std::to_string(a.bins)},
          {"name", a.name}};
}

}  // namespace waft
