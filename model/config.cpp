#include "model/config.hpp"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <sstream>

#include "host/error.hpp"

namespace waft {

namespace {

template <class T>
std::optional<T> scalar(const YAML::Node& n, const std::string& key, const std::string& path) {
  if (!n || n.IsNull()) return std::nullopt;
  try {
    return n.as<T>();
  } catch (const YAML::Exception&) {
    throw Error(path + ": " + key + " has the wrong type (got '" +
                (n.IsScalar() ? n.Scalar() : std::string("a list or map")) + "')");
  }
}

const HostTensor& need(const TensorMap& t, const std::string& key) {
  auto it = t.find(key);
  if (it == t.end()) throw Error("checkpoint is missing tensor '" + key + "'");
  const std::string& d = it->second.dtype;
  if (d != "F32" && d != "F16" && d != "BF16" && d != "F64")
    throw Error("tensor '" + key + "' has dtype " + it->second.dtype + ", expected a float type");
  return it->second;
}

int count_prefix(const TensorMap& t, const std::string& prefix, const std::string& suffix) {
  int n = 0;
  while (t.count(prefix + std::to_string(n) + suffix)) ++n;
  return n;
}

std::vector<int> taps(int depth, int n) {
  std::vector<int> idx;
  for (int i = 0; i < n; ++i) idx.push_back((i + 1) * depth / n - 1);
  return idx;
}

VitShape vit_shape(const TensorMap& t, const std::string& blocks) {
  VitShape v;
  v.depth = count_prefix(t, blocks, ".norm1.weight");
  if (v.depth == 0) throw Error("checkpoint is missing tensor '" + blocks + "0.norm1.weight'");
  v.dim = static_cast<int>(need(t, blocks + "0.norm1.weight").shape.at(0));
  v.mlp_hidden = static_cast<int>(need(t, blocks + "0.mlp.fc1.weight").shape.at(0));
  if (v.dim % 64)
    throw Error(blocks + "*: width " + std::to_string(v.dim) +
                " is not a multiple of 64 (heads of 64)");
  v.heads = v.dim / 64;
  return v;
}

// ARCH names of the official code and the widths they imply.
std::optional<int> arch_dim(const std::string& a) {
  if (a == "vits") return 384;
  if (a == "vitb") return 768;
  if (a == "vitl") return 1024;
  if (a == "vitt") return 192;
  return std::nullopt;
}

void check_arch(ModelConfig& c, const std::string& what, const std::string& arch, int dim) {
  if (arch.empty()) return;
  const auto d = arch_dim(arch);
  if (!d)
    c.warnings.push_back(what + " ARCH '" + arch +
                         "' is not an official name; using the shapes (width " +
                         std::to_string(dim) + ")");
  else if (*d != dim)
    c.warnings.push_back(what + " ARCH '" + arch + "' implies width " + std::to_string(*d) +
                         " but the weights have " + std::to_string(dim) + "; the weights win");
}

// Shortest round-trip text of a number: 16 -> "16", 0.5 -> "0.5".
std::string number(double v) {
  std::ostringstream s;
  s.precision(17);
  s << v;
  double back = 0;
  for (int p = 1; p <= 17; ++p) {
    std::ostringstream t;
    t.precision(p);
    t << v;
    back = std::stod(t.str());
    if (back == v) return t.str();
  }
  return s.str();
}

std::string join(const std::vector<int>& v) {
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) s += (i ? "," : "") + std::to_string(v[i]);
  return s;
}

std::optional<double> meta_number(const std::map<std::string, std::string>& m,
                                  const std::string& k) {
  auto it = m.find(k);
  if (it == m.end()) return std::nullopt;
  try {
    return std::stod(it->second);
  } catch (const std::exception&) {
    throw Error("safetensors metadata '" + k + "' = '" + it->second + "' is not a number");
  }
}

}  // namespace

YamlConfig read_yaml_config(const std::string& path) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::BadFile&) {
    throw Error(path + ": cannot read the config file");
  } catch (const YAML::Exception& e) {
    throw Error(path + ": not valid YAML (" + e.what() + ")");
  }
  if (!root.IsMap() || !root["WAFT"] || !root["WAFT"].IsMap())
    throw Error(path + ": no WAFT section (expected the official configs/*.yaml format)");
  const YAML::Node w = root["WAFT"];
  YamlConfig c;
  c.max_disp = scalar<double>(w["MAX_DISP"], "WAFT.MAX_DISP", path);
  if (c.max_disp && !(*c.max_disp > 0)) throw Error(path + ": WAFT.MAX_DISP must be positive");
  if (const YAML::Node loss = w["LOSS"]; loss) {
    if (!loss.IsSequence() || loss.size() == 0 || !loss[0].IsScalar())
      throw Error(path + ": WAFT.LOSS must be a list like ['mixlap_40']");
    const std::string l = loss[0].Scalar();
    const auto us = l.rfind('_');
    try {
      if (us == std::string::npos) throw std::invalid_argument(l);
      c.bins = std::stoi(l.substr(us + 1)) + 1;
    } catch (const std::exception&) {
      throw Error(path + ": WAFT.LOSS '" + l + "' does not end in _<number of bins - 1>");
    }
  }
  if (const YAML::Node fe = w["FEATURE_ENCODER"]; fe) {
    if (!fe.IsMap()) throw Error(path + ": WAFT.FEATURE_ENCODER must be a map");
    c.lora_rank = scalar<int>(fe["LORA_RANK"], "WAFT.FEATURE_ENCODER.LORA_RANK", path);
    c.lora_alpha = scalar<double>(fe["LORA_ALPHA"], "WAFT.FEATURE_ENCODER.LORA_ALPHA", path);
    c.encoder_arch =
        scalar<std::string>(fe["ARCH"], "WAFT.FEATURE_ENCODER.ARCH", path).value_or("");
  }
  if (const YAML::Node it = w["ITERATIVE_MODULE"]; it) {
    if (!it.IsMap()) throw Error(path + ": WAFT.ITERATIVE_MODULE must be a map");
    if (const YAML::Node task = it["TASK"]; task) {
      if (!task.IsSequence()) throw Error(path + ": WAFT.ITERATIVE_MODULE.TASK must be a list");
      c.iters = static_cast<int>(task.size());
    }
    for (const char* m : {"DELTA_ITER", "PROP_ITER"}) {
      const YAML::Node n = it[m];
      if (!n) continue;
      if (!n.IsMap()) throw Error(path + ": WAFT.ITERATIVE_MODULE." + m + " must be a map");
      const std::string key = std::string("WAFT.ITERATIVE_MODULE.") + m;
      if (auto p = scalar<int>(n["PATCH_SIZE"], key + ".PATCH_SIZE", path)) c.iter_patch_size = p;
      const std::string a = scalar<std::string>(n["ARCH"], key + ".ARCH", path).value_or("");
      (std::string(m) == "DELTA_ITER" ? c.delta_arch : c.prop_arch) = a;
    }
  }
  return c;
}

double resolve_lora_alpha(const YamlConfig* yaml, const Overrides& o,
                          const std::map<std::string, std::string>& metadata) {
  if (o.lora_alpha) return *o.lora_alpha;
  if (yaml && yaml->lora_alpha) return *yaml->lora_alpha;
  if (auto m = meta_number(metadata, "lora_alpha")) return *m;
  return 16.0;
}

ModelConfig resolve_config(const TensorMap& t, const YamlConfig* yaml, const Overrides& o,
                           const std::map<std::string, std::string>& metadata,
                           int lora_rank_merged) {
  ModelConfig c;
  const std::string enc = "encoder.encoder.";
  c.encoder = vit_shape(t, enc + "blocks.");
  c.encoder.taps = taps(c.encoder.depth, 4);
  c.layer_scale = t.count(enc + "blocks.0.ls1.gamma") > 0;
  const HostTensor& pe = need(t, enc + "patch_embed.proj.weight");
  if (pe.shape.size() != 4 || pe.shape[1] != 3 || pe.shape[2] != pe.shape[3] ||
      pe.shape[0] != c.encoder.dim)
    throw Error("tensor '" + enc + "patch_embed.proj.weight' has shape " + pe.shape_str() +
                ", expected (" + std::to_string(c.encoder.dim) + ", 3, k, k)");
  c.patch = static_cast<int>(pe.shape[2]);
  const HostTensor& pos = need(t, enc + "pos_embed");
  const int grid = static_cast<int>(std::lround(std::sqrt(double(pos.shape.at(1) - 1))));
  if (pos.shape.size() != 3 || grid * grid + 1 != pos.shape[1] || pos.shape[2] != c.encoder.dim)
    throw Error("tensor '" + enc + "pos_embed' has shape " + pos.shape_str() +
                ", expected (1, 1 + g*g, " + std::to_string(c.encoder.dim) + ")");
  c.pos_grid = grid;
  for (int i = 0; i < 4; ++i)
    c.out_c.push_back(static_cast<int>(
        need(t, "encoder.fmap_proj.projects." + std::to_string(i) + ".weight").shape.at(0)));
  c.hidden = c.out_c[0];
  for (auto [prefix, shape, outc] : {std::tuple{"prop_decoder.", &c.prop, &c.prop_out_c},
                                     std::tuple{"delta_decoder.", &c.delta, &c.delta_out_c}}) {
    *shape = vit_shape(t, std::string(prefix) + "blks.");
    const int stages = count_prefix(t, std::string(prefix) + "patch_embed.", ".conv.2.weight");
    if (stages < 1)
      throw Error("checkpoint is missing tensor '" + std::string(prefix) +
                  "patch_embed.0.conv.2.weight'");
    c.iter_patch = 1 << stages;
    shape->taps = taps(shape->depth, stages + 1);
    for (int i = 0; i <= stages; ++i)
      outc->push_back(static_cast<int>(
          need(t, std::string(prefix) + "proj.projects." + std::to_string(i) + ".weight")
              .shape.at(0)));
    c.res_layers = count_prefix(t, std::string(prefix) + "res_convs.", ".conv.2.weight");
  }
  c.bins = static_cast<int>(need(t, "prop_bins_head.fc2.weight").shape.at(0));
  c.lora_rank = lora_rank_merged;

  if (yaml) {
    check_arch(c, "FEATURE_ENCODER", yaml->encoder_arch, c.encoder.dim);
    check_arch(c, "DELTA_ITER", yaml->delta_arch, c.delta.dim);
    check_arch(c, "PROP_ITER", yaml->prop_arch, c.prop.dim);
    if (yaml->bins && *yaml->bins != c.bins)
      c.warnings.push_back("LOSS implies " + std::to_string(*yaml->bins) +
                           " bins but prop_bins_head has " + std::to_string(c.bins) + "; using " +
                           std::to_string(c.bins));
    if (yaml->iter_patch_size && *yaml->iter_patch_size != c.iter_patch)
      c.warnings.push_back("PATCH_SIZE " + std::to_string(*yaml->iter_patch_size) +
                           " disagrees with the " + std::to_string(c.iter_patch) +
                           " of the weights; using the weights'");
    if (yaml->lora_rank && lora_rank_merged && *yaml->lora_rank != lora_rank_merged)
      c.warnings.push_back("LORA_RANK " + std::to_string(*yaml->lora_rank) +
                           " disagrees with rank " + std::to_string(lora_rank_merged) +
                           " of the LoRA tensors; using the tensors'");
  }
  auto pick = [&](auto ov, auto yv, std::optional<double> mv, auto def, const char* what) {
    using T = decltype(def);
    if (ov) return static_cast<T>(*ov);
    if (yaml && yv) return static_cast<T>(*yv);
    if (mv) return static_cast<T>(*mv);
    c.notices.push_back(std::string("no ") + what + " in a config: using the official " +
                        std::to_string(def));
    return def;
  };
  c.max_disp = pick(o.max_disp, yaml ? yaml->max_disp : std::nullopt,
                    meta_number(metadata, "max_disp"), 800.0, "MAX_DISP");
  c.iters = pick(o.iters, yaml ? yaml->iters : std::nullopt, meta_number(metadata, "iters"), 3,
                 "TASK (iterations)");
  c.lora_alpha = resolve_lora_alpha(yaml, o, metadata);
  if (c.iters < 0) throw Error("iterations must be >= 0");
  if (!(c.max_disp > 0)) throw Error("max disparity must be positive");
  for (const auto& [k, v] : t) c.parameters += v.numel();
  const char* enc_name = c.encoder.dim == 384    ? "S"
                         : c.encoder.dim == 768  ? "B"
                         : c.encoder.dim == 1024 ? "L"
                                                 : nullptr;
  if (enc_name && c.prop.dim == 384 && c.delta.dim == 384 && c.bins == 41)
    c.name = std::string("DAv2") + enc_name + "-" + std::to_string(c.iters + 1);
  return c;
}

std::string ModelConfig::describe() const {
  std::ostringstream s;
  s << "model:        " << (name.empty() ? "custom" : name) << "\n"
    << "encoder:      DINOv2 width " << encoder.dim << ", " << encoder.depth << " blocks, "
    << encoder.heads << " heads, MLP " << encoder.mlp_hidden << ", patch " << patch
    << ", layer-scale " << (layer_scale ? "yes" : "no") << ", taps " << join(encoder.taps) << "\n"
    << "DPT widths:   " << join(out_c) << " -> hidden " << hidden << "\n"
    << "prop module:  ViT width " << prop.dim << ", " << prop.depth << " blocks, taps "
    << join(prop.taps) << "\n"
    << "delta module: ViT width " << delta.dim << ", " << delta.depth << " blocks, taps "
    << join(delta.taps) << ", patch " << iter_patch << ", " << res_layers
    << " high-resolution blocks\n"
    << "bins:         " << bins << ", MAX_DISP " << number(max_disp) << "\n"
    << "iterations:   T = " << iters << " regression steps after the classification step\n"
    << "LoRA:         "
    << (lora_rank ? "rank " + std::to_string(lora_rank) + ", alpha " + number(lora_alpha) +
                        " (merged at load)"
                  : std::string("none (merged weights)"))
    << "\n"
    << "parameters:   " << parameters << "\n";
  return s.str();
}

std::map<std::string, std::string> ModelConfig::to_metadata() const {
  return {{"format", "waft-stereo"},          {"max_disp", number(max_disp)},
          {"iters", std::to_string(iters)},   {"bins", std::to_string(bins)},
          {"lora_alpha", number(lora_alpha)}, {"name", name}};
}

}  // namespace waft
