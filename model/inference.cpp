#include "model/inference.hpp"

#include <array>
#include <cmath>

#include "host/ops/eltwise.hpp"
#include "host/ops/image.hpp"
#include "host/ops/resize.hpp"
#include "host/ops/softmax.hpp"
#include "host/ops/tiling.hpp"

namespace waft {

std::vector<std::pair<int, int>> tile_origins(int size, int tile) {
  std::vector<std::pair<int, int>> o;
  const int step = tile - 16;
  for (int i = 0; i < size; i += step) {
    const int start = std::min(i + tile, size) - tile;
    // A repeated origin weighs twice in the official blend: count it rather than rerun it.
    if (!o.empty() && o.back().first == start)
      ++o.back().second;
    else
      o.emplace_back(start, 1);
  }
  return o;
}

std::pair<int, int> fit_tile(WaftModel& model, int H, int W, double factor, size_t budget) {
  const int Hs = std::max(1, int(std::floor(H * factor + 1e-9)));
  const int Ws = std::max(1, int(std::floor(W * factor + 1e-9)));
  WaftGraphOptions plan_only;
  plan_only.compile = false;
  plan_only.profile = false;
  auto need = [&](int h, int w) {
    WaftGraph g(model, h, w, plan_only);
    return g.graph().plan().peak_bytes + g.graph().memory_plan().external_bytes;
  };
  const size_t full = need(Hs, Ws);
  if (full <= budget) return {0, 0};
  // Activations grow with the pixels: start from the square tile the ratio suggests, then
  // shrink by 16 until one fits.
  const double ratio = double(budget) / double(full);
  int side = int(std::sqrt(ratio * double(Hs) * Ws)) / 16 * 16;
  side = std::min(side, (std::max(Hs, Ws) + 15) / 16 * 16);
  for (; side >= 32; side -= 16) {
    const int th = std::min(side, (Hs + 15) / 16 * 16), tw = std::min(side, (Ws + 15) / 16 * 16);
    if (need(std::max(th, 32), std::max(tw, 32)) <= budget)
      return {std::max(th, 32), std::max(tw, 32)};
  }
  throw Error("not even a 32x32 tile fits in " + std::to_string(budget >> 20) +
              " MiB of device memory (the weights alone may not fit)");
}

// One factor of the hierarchy: the graphs that resize and pad, cut tiles, run the network,
// blend, and bring the result back to the input size.
struct Inference::Level {
  double factor = 1;
  int Hs = 0, Ws = 0;  // scaled size
  int Hq = 0, Wq = 0;  // padded up to the tile
  ops::Padding pad;    // the size padder's split
  bool tiled = false, warm = false;
  std::vector<std::array<float, 3>> origins;  // (row, column, multiplicity) per tile
  std::unique_ptr<Graph> pre, crop, blend, post;
  std::unique_ptr<WaftGraph> net;
  TensorId left = kNoTensor, right = kNoTensor, origin = kNoTensor;
  TensorId disparity = kNoTensor, uncertainty = kNoTensor;  // in post, H x W
  std::vector<TensorId> iter_disp, iter_info;               // in post, H x W
};

Inference::Inference(WaftModel& model, int H, int W, InferenceOptions o)
    : model_(model), height_(H), width_(W), options_(std::move(o)) {
  if (options_.factors.empty()) options_.factors = {1.0};
  const bool tiled = options_.tile_h > 0 || options_.tile_w > 0;
  if (tiled && (options_.tile_h <= 16 || options_.tile_w <= 16 || options_.tile_h % 16 ||
                options_.tile_w % 16))
    throw Error("tile " + std::to_string(options_.tile_h) + "x" + std::to_string(options_.tile_w) +
                " must be multiples of 16 larger than 16");
  for (size_t i = 0; i < options_.factors.size(); ++i) {
    const double f = options_.factors[i];
    if (!(f > 0 && f <= 1)) throw Error("scale factor " + std::to_string(f) + " is outside (0, 1]");
    if (i && !(f > options_.factors[i - 1]))
      throw Error("hierarchy factors must increase (coarse to fine)");
  }
  auto dev = model_.device();
  const int T = model_.config().iters;
  // Iterations whose outputs are blended and returned: all, or the last only.
  const int first_kept = options_.all_iterations ? 0 : T - 1;
  if (T < 1 && (tiled || options_.factors.size() > 1 || options_.factors[0] != 1.0))
    throw Error("tiled, scaled and hierarchical inference need at least one iteration");
  const GraphOptions go = model_.graph_options(options_.profile);
  TensorId first_left = kNoTensor, first_right = kNoTensor;
  Level* prev = nullptr;
  for (double f : options_.factors) {
    auto L = std::make_unique<Level>();
    L->factor = f;
    // floor(size * factor), as F.interpolate(scale_factor=) sizes its output.
    L->Hs = static_cast<int>(std::floor(H * f + 1e-9));
    L->Ws = static_cast<int>(std::floor(W * f + 1e-9));
    if (L->Hs < 1 || L->Ws < 1)
      throw Error("scale factor " + std::to_string(f) + " leaves no pixels");
    L->tiled = tiled;
    L->warm = prev != nullptr;
    const std::string lv = "level" + std::to_string(levels_.size());
    L->pre = std::make_unique<Graph>(dev, go);
    Graph& pre = *L->pre;
    if (first_left == kNoTensor) {
      L->left = pre.input("left", Shape{1, H, W, 3});
      L->right = pre.input("right", Shape{1, H, W, 3});
    } else {
      L->left = pre.external("left", Shape{1, H, W, 3}, levels_[0]->pre->desc(first_left).buffer);
      L->right =
          pre.external("right", Shape{1, H, W, 3}, levels_[0]->pre->desc(first_right).buffer);
    }
    TensorId prev_disp = kNoTensor;
    if (prev)
      prev_disp =
          pre.external("disp_prev", Shape{1, H, W, 1}, prev->post->desc(prev->disparity).buffer);

    WaftGraphOptions wo;
    wo.profile = options_.profile;
    wo.disp_init = L->warm;
    if (!tiled) {
      L->net = std::make_unique<WaftGraph>(model_, L->Hs, L->Ws, wo);
      Graph& ng = L->net->graph();
      auto ext = [&](const char* n, TensorId t) {
        return pre.external(n, ng.shape(t), ng.desc(t).buffer);
      };
      ops::resize_bilinear_into(pre, lv + ".scale.left", L->left,
                                ext("net.left", L->net->left_input()));
      ops::resize_bilinear_into(pre, lv + ".scale.right", L->right,
                                ext("net.right", L->net->right_input()));
      if (L->warm) {
        // The previous result at this scale, times the factor (disparities scale with width).
        const TensorId r = ops::resize_bilinear(pre, lv + ".scale.disp", prev_disp, L->Hs, L->Ws);
        const TensorId s = ops::unary(pre, lv + ".scale.disp.x", r, ops::Act::None, float(f), 0.f);
        const TensorId dst = ext("net.disp_init", L->net->disp_init_input());
        ops::resize_bilinear_into(pre, lv + ".disp_init", s, dst);  // same size: a copy
      }
      pre.compile();
    } else {
      const int th = options_.tile_h, tw = options_.tile_w;
      L->Hq = std::max(L->Hs, th);
      L->Wq = std::max(L->Ws, tw);
      const int ph = L->Hq - L->Hs, pw = L->Wq - L->Ws;
      L->pad = ops::Padding{ph / 2, ph - ph / 2, pw / 2, pw - pw / 2};
      // Resize, then pad with raw zeros (black, before the network normalises).
      auto scaled = [&](TensorId x, const std::string& n) {
        const TensorId r = ops::resize_bilinear(pre, lv + ".scale." + n, x, L->Hs, L->Ws);
        const TensorId p = ops::zero_pad(pre, lv + ".pad." + n, r, L->pad);
        pre.mark_output(p);
        return p;
      };
      const TensorId PL = scaled(L->left, "left"), PR = scaled(L->right, "right");
      TensorId PD = kNoTensor;
      if (L->warm) {
        const TensorId r = ops::resize_bilinear(pre, lv + ".scale.disp", prev_disp, L->Hs, L->Ws);
        const TensorId s = ops::unary(pre, lv + ".scale.disp.x", r, ops::Act::None, float(f), 0.f);
        PD = ops::zero_pad(pre, lv + ".pad.disp", s, L->pad);
        pre.mark_output(PD);
      }
      std::vector<TensorId> acc_disp, acc_info;
      for (int t = first_kept; t < T; ++t) {
        acc_disp.push_back(pre.tensor(lv + ".acc.disp" + std::to_string(t),
                                      Shape{1, L->Hq, L->Wq, 1}, DType::F32));
        acc_info.push_back(pre.tensor(lv + ".acc.info" + std::to_string(t),
                                      Shape{1, L->Hq, L->Wq, 4}, DType::F32));
      }
      // Float accumulators whatever the storage (host/ops/tiling.hpp).
      const TensorId wsum = pre.tensor(lv + ".acc.weights", Shape{1, L->Hq, L->Wq, 1}, DType::F32);
      for (TensorId a : acc_disp) ops::zero(pre, pre.desc(a).name + ".zero", a), pre.mark_output(a);
      for (TensorId a : acc_info) ops::zero(pre, pre.desc(a).name + ".zero", a), pre.mark_output(a);
      ops::zero(pre, lv + ".acc.weights.zero", wsum);
      pre.mark_output(wsum);
      pre.compile();

      L->net = std::make_unique<WaftGraph>(model_, th, tw, wo);
      Graph& ng = L->net->graph();
      L->crop = std::make_unique<Graph>(dev, go);
      Graph& crop = *L->crop;
      // Float whatever the storage: half would round tile origins above 2048 (kernels/tiling.cl).
      L->origin = crop.input("origin", Shape{1, 1, 1, 3}, DType::F32);
      auto from = [](Graph& g, Graph& owner, TensorId t, const std::string& n) {
        return g.external(n, owner.shape(t), owner.desc(t).buffer, owner.desc(t).dtype);
      };
      ops::crop_at(crop, lv + ".crop.left", from(crop, pre, PL, "PL"), L->origin,
                   from(crop, ng, L->net->left_input(), "net.left"));
      ops::crop_at(crop, lv + ".crop.right", from(crop, pre, PR, "PR"), L->origin,
                   from(crop, ng, L->net->right_input(), "net.right"));
      if (L->warm)
        ops::crop_at(crop, lv + ".crop.disp", from(crop, pre, PD, "PD"), L->origin,
                     from(crop, ng, L->net->disp_init_input(), "net.disp_init"));
      crop.compile();

      L->blend = std::make_unique<Graph>(dev, go);
      Graph& bl = *L->blend;
      const TensorId org = from(bl, crop, L->origin, "origin");
      const TensorId win = bl.constant("window", Shape{1, th, tw, 1}, ops::gaussian_window(th, tw));
      const TensorId ones =
          bl.constant("ones", Shape{1, th, tw, 1}, std::vector<float>(size_t(th) * tw, 1.f));
      for (int t = first_kept; t < T; ++t) {
        const size_t k = size_t(t - first_kept);
        ops::blend_at(bl, lv + ".blend.disp" + std::to_string(t),
                      from(bl, ng, L->net->iter_disparity()[t], "d"), win, org,
                      from(bl, pre, acc_disp[k], "ad"));
        ops::blend_at(bl, lv + ".blend.info" + std::to_string(t),
                      from(bl, ng, L->net->iter_info()[t], "i"), win, org,
                      from(bl, pre, acc_info[k], "ai"));
      }
      ops::blend_at(bl, lv + ".blend.weights", win, ones, org, from(bl, pre, wsum, "w"));
      bl.compile();

      for (auto [oy, my] : tile_origins(L->Hq, th))
        for (auto [ox, mx] : tile_origins(L->Wq, tw))
          L->origins.push_back({float(oy), float(ox), float(my * mx)});

      // Post: normalise by the summed window, then continue as the untiled path with the
      // padding cropped away.
      L->post = std::make_unique<Graph>(dev, go);
      Graph& post = *L->post;
      const TensorId w = from(post, pre, wsum, "w");
      auto finish = [&](TensorId acc, const std::string& n) {
        const TensorId a = ops::divide_by(post, lv + ".norm." + n, from(post, pre, acc, n), w);
        return ops::crop(post, lv + ".unpad." + n, a, L->pad.top, L->pad.left, L->Hs, L->Ws);
      };
      for (size_t k = 0; k < acc_disp.size(); ++k) {
        L->iter_disp.push_back(finish(acc_disp[k], "disp" + std::to_string(k)));
        L->iter_info.push_back(finish(acc_info[k], "info" + std::to_string(k)));
      }
    }
    if (!tiled) {
      L->post = std::make_unique<Graph>(dev, go);
      Graph& ng = L->net->graph();
      for (int t = first_kept; t < T; ++t) {
        L->iter_disp.push_back(L->post->external("d" + std::to_string(t),
                                                 ng.shape(L->net->iter_disparity()[t]),
                                                 ng.desc(L->net->iter_disparity()[t]).buffer));
        L->iter_info.push_back(L->post->external("i" + std::to_string(t),
                                                 ng.shape(L->net->iter_info()[t]),
                                                 ng.desc(L->net->iter_info()[t]).buffer));
      }
    }
    // Back to the input size (bilinear, align_corners=True); disparities divided by the factor.
    Graph& post = *L->post;
    for (size_t t = 0; t < L->iter_disp.size(); ++t) {
      const std::string n = lv + ".out" + std::to_string(t);
      const TensorId d = ops::resize_bilinear(post, n + ".disp.resize", L->iter_disp[t], H, W);
      L->iter_disp[t] = ops::unary(post, n + ".disp", d, ops::Act::None, float(1.0 / f), 0.f);
      L->iter_info[t] = ops::resize_bilinear(post, n + ".info", L->iter_info[t], H, W);
      post.mark_output(L->iter_disp[t]);
      post.mark_output(L->iter_info[t]);
    }
    L->disparity = L->iter_disp.back();
    L->uncertainty = ops::softmax_pick(post, lv + ".uncertainty", L->iter_info.back(), {0, 2}, 0);
    post.mark_output(L->uncertainty);
    post.compile();
    if (first_left == kNoTensor) {
      first_left = L->left;
      first_right = L->right;
    }
    prev = L.get();
    levels_.push_back(std::move(L));
  }
}

Inference::~Inference() = default;

size_t Inference::levels() const {
  return levels_.size();
}

int Inference::tiles_per_level(size_t level) const {
  const Level& L = *levels_.at(level);
  return L.tiled ? static_cast<int>(L.origins.size()) : 1;
}

size_t Inference::peak_device_bytes() const {
  size_t peak = 0;
  for (const auto& L : levels_) {
    size_t lv = L->net->graph().memory_plan().peak_bytes;
    for (const Graph* g : {L->pre.get(), L->crop.get(), L->blend.get(), L->post.get()})
      if (g) lv += g->memory_plan().peak_bytes;
    peak = std::max(peak, lv);
  }
  return peak;
}

WaftOutputs Inference::run(const std::vector<float>& left, const std::vector<float>& right) {
  const size_t n = size_t(height_) * width_ * 3;
  if (left.size() != n || right.size() != n)
    throw Error("images do not match this inference's size");
  Level& first = *levels_.front();
  first.pre->write(first.left, left);
  first.pre->write(first.right, right);
  for (auto& L : levels_) {
    L->pre->enqueue();
    if (L->tiled) {
      for (const auto& o : L->origins) {
        L->crop->write_async(L->origin, o.data());  // kept alive in L->origins
        L->crop->enqueue();
        L->net->graph().enqueue();
        L->blend->enqueue();
      }
    } else {
      L->net->graph().enqueue();
    }
    L->post->enqueue();
  }
  Level& last = *levels_.back();
  last.post->finish();
  WaftOutputs out;
  out.height = height_;
  out.width = width_;
  for (TensorId t : last.iter_disp) out.iter_disparity.push_back(last.post->read(t));
  for (TensorId t : last.iter_info) out.iter_info.push_back(last.post->read(t));
  out.disparity = out.iter_disparity.back();
  out.uncertainty = last.post->read(last.uncertainty);
  out.iterations = model_.config().iters;  // tiles and levels always run every iteration
  return out;
}

}  // namespace waft
