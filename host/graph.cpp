#include "host/graph.hpp"

#include <algorithm>
#include <chrono>
#include <functional>
#include <numeric>

#include "host/half.hpp"

namespace waft {

namespace {

size_t align_up(size_t v, size_t a) {
  return (v + a - 1) / a * a;
}

// What the compiled kernel itself allows on this device (CL_KERNEL_WORK_GROUP_SIZE can be below
// the device's limit, e.g. for register pressure on a GPU) and the local memory it declares.
void check_kernel_limits(const NodeDesc& n, const cl::Kernel& k, const DeviceInfo& info) {
  size_t wg = 0;
  cl_ulong local = 0;
  cl_try("querying kernel " + n.kernel + " of kernels/" + n.family + ".cl", [&] {
    wg = k.getWorkGroupInfo<CL_KERNEL_WORK_GROUP_SIZE>(info.device);
    local = k.getWorkGroupInfo<CL_KERNEL_LOCAL_MEM_SIZE>(info.device);
  });
  size_t items = 1;
  for (size_t d : n.local) items *= d;
  if (!n.local.empty() && items > wg)
    throw Error("graph: node '" + n.name + "' (" + n.family + "/" + n.kernel +
                "): " + std::to_string(items) + " work-items a group, the kernel allows " +
                std::to_string(wg) + " on " + info.name + " (CL_KERNEL_WORK_GROUP_SIZE)");
  if (local > info.local_mem_bytes)
    throw Error("graph: node '" + n.name + "' (" + n.family + "/" + n.kernel +
                "): " + std::to_string(local) + " bytes of local memory, " + info.name + " has " +
                std::to_string(info.local_mem_bytes) + " (CL_KERNEL_LOCAL_MEM_SIZE)");
}

}  // namespace

cl::Buffer ConstantPool::find(const std::string& name, const Shape& shape) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = buffers_.find(name);
  if (it == buffers_.end() || it->second.first != shape) return cl::Buffer();
  return it->second.second;
}

cl::Buffer ConstantPool::add(const std::string& name, const Shape& shape, cl::Buffer buffer) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = buffers_.find(name);
  if (it != buffers_.end() && it->second.first == shape) return it->second.second;
  const auto size = [](const cl::Buffer& b) { return b() ? b.getInfo<CL_MEM_SIZE>() : 0; };
  if (it != buffers_.end()) bytes_ -= size(it->second.second);
  bytes_ += size(buffer);
  buffers_[name] = {shape, buffer};
  return buffer;
}

size_t ConstantPool::bytes() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return bytes_;
}

Graph::Graph(std::shared_ptr<Device> device, GraphOptions options)
    : device_(std::move(device)), options_(options), tuning_(device_->tuning()) {}

size_t Graph::check(TensorId t) const {
  if (t < 0 || t >= static_cast<TensorId>(tensors_.size()))
    throw Error("graph: invalid tensor id " + std::to_string(t));
  return static_cast<size_t>(t);
}

TensorId Graph::add_tensor(TensorDesc d) {
  if (compiled_) throw Error("graph: cannot add tensor '" + d.name + "' after compile()");
  if (d.shape.n <= 0 || d.shape.h <= 0 || d.shape.w <= 0 || d.shape.c <= 0)
    throw Error("graph: tensor '" + d.name + "' has an empty shape " + d.shape.str());
  // Names stay unique so that lookups (and dumps against reference intermediates) are exact.
  if (by_name_.count(d.name)) {
    int k = 2;
    while (by_name_.count(d.name + "#" + std::to_string(k))) ++k;
    d.name += "#" + std::to_string(k);
  }
  const TensorId id = static_cast<TensorId>(tensors_.size());
  by_name_[d.name] = id;
  tensors_.push_back(std::move(d));
  return id;
}

TensorId Graph::input(const std::string& name, Shape shape) {
  return input(name, shape, options_.storage);
}

TensorId Graph::input(const std::string& name, Shape shape, DType dtype) {
  TensorDesc d;
  d.name = name;
  d.shape = shape;
  d.dtype = dtype;
  d.is_input = true;
  return add_tensor(std::move(d));
}

TensorId Graph::tensor(const std::string& name, Shape shape) {
  return tensor(name, shape, options_.storage);
}

TensorId Graph::tensor(const std::string& name, Shape shape, DType dtype) {
  TensorDesc d;
  d.name = name;
  d.shape = shape;
  d.dtype = dtype;
  return add_tensor(std::move(d));
}

TensorId Graph::external(const std::string& name, Shape shape, cl::Buffer buffer) {
  return external(name, shape, std::move(buffer), options_.storage);
}

TensorId Graph::external(const std::string& name, Shape shape, cl::Buffer buffer, DType dtype) {
  if (!buffer())
    throw Error("graph: external tensor '" + name +
                "' has no buffer (compile the graph that owns it first)");
  TensorDesc d;
  d.name = name;
  d.shape = shape;
  d.dtype = dtype;
  d.is_external = true;
  // A buffer made for another storage type or shape would be read past its end.
  const size_t have = cl_try("querying the buffer of external tensor '" + name + "'",
                             [&] { return buffer.getInfo<CL_MEM_SIZE>(); });
  if (have < d.bytes())
    throw Error("graph: external tensor '" + name + "' " + shape.str() + " " + dtype_name(dtype) +
                " needs " + std::to_string(d.bytes()) + " bytes, its buffer has " +
                std::to_string(have));
  d.buffer = std::move(buffer);
  return add_tensor(std::move(d));
}

TensorId Graph::constant(const std::string& name, Shape shape, const std::vector<float>& data) {
  return constant(name, shape, data, options_.storage);
}

TensorId Graph::constant(const std::string& name, Shape shape, const std::vector<float>& data,
                         DType dtype) {
  if (data.size() != shape.numel())
    throw Error("graph: constant '" + name + "' has " + std::to_string(data.size()) +
                " values for shape " + shape.str());
  if (options_.constants) {
    if (cl::Buffer b = options_.constants->find(name, shape); b())
      return external(name, shape, b, dtype);
  }
  std::vector<uint16_t> half;
  if (dtype == DType::F16) half = float_to_half(data);
  void* host = dtype == DType::F16 ? static_cast<void*>(half.data())
                                   : static_cast<void*>(const_cast<float*>(data.data()));
  cl::Buffer buf = cl_try("allocating constant '" + name + "'", [&] {
    return cl::Buffer(device_->context(), CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR,
                      data.size() * dtype_bytes(dtype), host);
  });
  if (options_.constants) buf = options_.constants->add(name, shape, buf);
  return external(name, shape, std::move(buf), dtype);
}

TensorId Graph::constant(const std::string& name, Shape shape,
                         const std::function<std::vector<float>()>& make, DType dtype) {
  if (options_.constants) {
    if (cl::Buffer b = options_.constants->find(name, shape); b())
      return external(name, shape, b, dtype);
  }
  return constant(name, shape, make(), dtype);
}

TensorId Graph::view(const std::string& name, TensorId base, Shape shape, size_t byte_offset) {
  unplan();  // a residual alias may be the base: the view must see the tensor's own bytes
  TensorId root = base;
  while (tensors_.at(check(root)).view_of != kNoTensor) {
    byte_offset += tensors_[root].view_offset;
    root = tensors_[root].view_of;
  }
  TensorDesc d;
  d.name = name;
  d.shape = shape;
  d.dtype = tensors_[root].dtype;
  d.view_of = root;
  d.view_offset = byte_offset;
  if (byte_offset + d.bytes() > tensors_[root].bytes())
    throw Error("graph: view '" + name + "' " + shape.str() + " at byte " +
                std::to_string(byte_offset) + " exceeds tensor '" + tensors_[root].name + "' " +
                tensors_[root].shape.str());
  return add_tensor(std::move(d));
}

void Graph::mark_output(TensorId t) {
  check(t);
  unplan();
  tensors_[t].is_output = true;
}

// plan() may run before the graph is complete (to see whether it fits a device). Its residual
// aliases assumed the uses known then, and it lengthened lifetimes (views' uses, inputs, outputs):
// a later node, output mark or view undoes them, and the next plan starts from the nodes again.
void Graph::unplan() {
  if (!planned_) return;
  planned_ = false;
  for (TensorDesc& t : tensors_) {
    if (t.residual_alias) {
      t.view_of = kNoTensor;
      t.view_offset = 0;
      t.residual_alias = false;
    }
    t.first_use = t.last_use = -1;
  }
  for (int i = 0; i < static_cast<int>(nodes_.size()); ++i) note_uses(nodes_[i], i);
}

void Graph::note_uses(const NodeDesc& node, int index) {
  for (const Arg& a : node.args) {
    if (!a.is_tensor()) continue;
    TensorDesc& t = tensors_.at(check(a.tensor));
    if (t.first_use < 0) t.first_use = index;
    t.last_use = index;
  }
}

TensorId Graph::find(const std::string& name) const {
  auto it = by_name_.find(name);
  return it == by_name_.end() ? kNoTensor : it->second;
}

int Graph::add_node(NodeDesc node) {
  if (compiled_) throw Error("graph: cannot add node '" + node.name + "' after compile()");
  unplan();
  if (node.global.empty() || node.global.size() > 3)
    throw Error("graph: node '" + node.name + "' needs 1 to 3 global dimensions");
  if (!node.local.empty()) {
    if (node.local.size() != node.global.size())
      throw Error("graph: node '" + node.name + "' has local and global sizes of different rank");
    for (size_t d = 0; d < node.global.size(); ++d)
      if (node.local[d] == 0 || node.global[d] % node.local[d] != 0)
        throw Error("graph: node '" + node.name + "': global size " +
                    std::to_string(node.global[d]) + " is not a multiple of local size " +
                    std::to_string(node.local[d]) + " (OpenCL 1.2 has no partial work-groups)");
    // The device's limits, named here rather than left to CL_INVALID_WORK_GROUP_SIZE at enqueue.
    const DeviceInfo& info = device_->info();
    size_t items = 1;
    for (size_t d = 0; d < node.local.size(); ++d) {
      items *= node.local[d];
      if (node.local[d] > info.max_work_item_sizes[d])
        throw Error("graph: node '" + node.name + "' (" + node.family + "/" + node.kernel +
                    "): local size " + std::to_string(node.local[d]) + " in dimension " +
                    std::to_string(d) + " exceeds CL_DEVICE_MAX_WORK_ITEM_SIZES[" +
                    std::to_string(d) + "] = " + std::to_string(info.max_work_item_sizes[d]) +
                    " of " + info.name);
    }
    if (items > info.max_work_group_size)
      throw Error("graph: node '" + node.name + "' (" + node.family + "/" + node.kernel +
                  "): " + std::to_string(items) +
                  " work-items a group exceed CL_DEVICE_MAX_WORK_GROUP_SIZE = " +
                  std::to_string(info.max_work_group_size) + " of " + info.name);
  }
  const int index = static_cast<int>(nodes_.size());
  note_uses(node, index);
  nodes_.push_back(std::move(node));
  return index;
}

// In-place residual adds. A node that adds a residual R into its output Y (NodeDesc::
// residual_arg) and is R's last use writes Y over R: Y becomes a full view of R (of R's base when
// R is itself such a view, so that a chain of residual blocks, the ViT's token stream or the
// ResNet blocks', runs in one tensor's bytes). Besides the memory, the output's cache lines are
// then the ones the residual just brought in, where a separate output had each line fetched
// before its first write: Zen 3, a 272x480 48 -> 48 Winograd convolution with a residual,
// 9-17 % faster in place, the direct one 3-4 % (`waft-bench-ops conv3x3 272 480 48 48
// --winograd 6 --residual --in-place`, bench/RESULTS.md, 2026-12-24). Inputs, outputs,
// external tensors and tensors with other views stay as they are, as do pairs whose tensors
// appear in other arguments of the node.
void Graph::alias_residual_outputs() {
  if (!options_.reuse_memory) return;
  const size_t count = tensors_.size();
  // One level: Graph::view resolves a view of a view to its root, and the aliases below point at
  // a root too.
  auto root = [&](TensorId t) {
    return tensors_[t].view_of == kNoTensor ? t : tensors_[t].view_of;
  };
  std::vector<int> group_last(count, -1);
  std::vector<bool> other_views(count, false), has_views(count, false);
  for (TensorId id = 0; id < tensor_count(); ++id) {
    const TensorDesc& t = tensors_[id];
    const TensorId r = root(id);
    group_last[r] = std::max(group_last[r], t.last_use);
    if (t.view_of != kNoTensor) {
      has_views[r] = true;
      if (!t.residual_alias) other_views[r] = true;
    }
  }
  auto kept = [](const TensorDesc& t) { return t.is_input || t.is_output || t.is_external; };
  for (int i = 0; i < static_cast<int>(nodes_.size()); ++i) {
    const NodeDesc& n = nodes_[i];
    if (n.residual_arg < 0 || n.residual_out_arg < 0) continue;
    const TensorId r = n.args.at(n.residual_arg).tensor, y = n.args.at(n.residual_out_arg).tensor;
    const TensorId base = root(r);
    TensorDesc& Y = tensors_[y];
    const TensorDesc& B = tensors_[base];
    if (y == base || Y.view_of != kNoTensor || has_views[y] || kept(Y) || kept(B) ||
        other_views[base] || (r != base && !tensors_[r].residual_alias) || group_last[base] != i ||
        Y.first_use != i || Y.bytes() != B.bytes() || Y.dtype != B.dtype)
      continue;
    bool alone = true;  // neither tensor in any other argument of the node
    for (size_t a = 0; a < n.args.size(); ++a) {
      if (!n.args[a].is_tensor() || int(a) == n.residual_arg || int(a) == n.residual_out_arg)
        continue;
      const TensorId t = n.args[a].tensor;
      if (root(t) == base || root(t) == y) alone = false;
    }
    if (!alone) continue;
    Y.view_of = base;
    Y.view_offset = 0;
    Y.residual_alias = true;
    has_views[base] = true;
    group_last[base] = std::max(group_last[base], Y.last_use);
  }
}

void Graph::plan_memory() {
  alias_residual_outputs();
  const int last = std::max(0, static_cast<int>(nodes_.size()) - 1);
  const size_t align = std::max<size_t>(device_->info().base_addr_align_bytes, 64);
  std::vector<TensorId> planned;
  plan_ = MemoryPlan{};
  // A view's uses (and its input/output marks) are its base's.
  for (TensorDesc& v : tensors_) {
    if (v.view_of == kNoTensor) continue;
    TensorDesc& r = tensors_[v.view_of];
    if (v.first_use >= 0) {
      r.first_use = r.first_use < 0 ? v.first_use : std::min(r.first_use, v.first_use);
      r.last_use = std::max(r.last_use, v.last_use);
    }
    r.is_output = r.is_output || v.is_output;
    r.is_input = r.is_input || v.is_input;
  }
  for (TensorId id = 0; id < tensor_count(); ++id) {
    TensorDesc& t = tensors_[id];
    if (t.view_of != kNoTensor) continue;
    if (t.is_external) {
      plan_.external_bytes += t.bytes();
      continue;
    }
    // Inputs live throughout, so that a replay without rewriting them gives the same result.
    if (t.is_input) t.first_use = 0;
    if (t.is_input || t.is_output || t.first_use < 0) t.last_use = last;
    if (t.first_use < 0) t.first_use = 0;  // never used: still allocated, lives throughout
    planned.push_back(id);
    plan_.sum_bytes += align_up(t.bytes(), align);
  }
  plan_.tensors = static_cast<int>(planned.size());
  for (const TensorDesc& t : tensors_) plan_.residual_aliases += t.residual_alias;
  planned_ = true;
  if (!options_.reuse_memory) {
    size_t next = 0;
    for (TensorId id : planned) {
      tensors_[id].offset = next;
      next += align_up(tensors_[id].bytes(), align);
    }
    plan_.peak_bytes = next;
    return;
  }
  // Greedy placement: in a given order, each tensor takes the lowest offset that does not
  // overlap any already placed tensor whose lifetime intersects its own. No order is best for
  // every graph (largest first had been the only one: removing two unread 85 MB tensors from
  // DAv2S-4 at 544x960 made its arena 4 MiB larger), so a few are tried and the smallest arena
  // kept; each placement is quadratic in the tensors, a few ms for the network's thousands.
  // DAv2S-4 arenas, largest first / longest-lived first / bytes x lifetime (2026-12-18): 274 /
  // 251 / 263 MiB at 544x960, 68 / 62 / 65 at 272x480, 1099 / 1006 / 1055 at 1088x1920 (in the
  // order the graph runs: 298, 74, 1195, not kept).
  auto place = [&](const std::vector<TensorId>& order, std::vector<size_t>& offsets) {
    std::vector<TensorId> placed;
    std::vector<std::pair<size_t, size_t>> busy;  // [begin, end) byte ranges in use
    size_t peak = 0;
    for (TensorId id : order) {
      const TensorDesc& t = tensors_[id];
      const size_t size = align_up(t.bytes(), align);
      busy.clear();
      for (TensorId o : placed) {
        const TensorDesc& u = tensors_[o];
        if (u.first_use <= t.last_use && t.first_use <= u.last_use)
          busy.emplace_back(offsets[o], offsets[o] + align_up(u.bytes(), align));
      }
      std::sort(busy.begin(), busy.end());
      size_t candidate = 0;
      for (const auto& [b, e] : busy) {
        if (candidate + size <= b) break;
        candidate = std::max(candidate, e);
      }
      offsets[id] = candidate;
      placed.push_back(id);
      peak = std::max(peak, candidate + size);
    }
    return peak;
  };
  auto bytes_of = [&](TensorId a) { return tensors_[a].bytes(); };
  auto span_of = [&](TensorId a) { return tensors_[a].last_use - tensors_[a].first_use; };
  using Less = std::function<bool(TensorId, TensorId)>;
  const Less orders[] = {
      // largest first
      [&](TensorId a, TensorId b) {
        return bytes_of(a) != bytes_of(b) ? bytes_of(a) > bytes_of(b) : a < b;
      },
      // longest-lived first, then largest
      [&](TensorId a, TensorId b) {
        if (span_of(a) != span_of(b)) return span_of(a) > span_of(b);
        return bytes_of(a) != bytes_of(b) ? bytes_of(a) > bytes_of(b) : a < b;
      },
      // most bytes x lifetime first
      [&](TensorId a, TensorId b) {
        const double ka = double(bytes_of(a)) * (span_of(a) + 1);
        const double kb = double(bytes_of(b)) * (span_of(b) + 1);
        return ka != kb ? ka > kb : a < b;
      },
  };
  std::vector<size_t> offsets(tensors_.size()), best_offsets;
  size_t best = 0;
  for (const Less& less : orders) {
    std::vector<TensorId> order = planned;
    std::sort(order.begin(), order.end(), less);
    const size_t peak = place(order, offsets);
    if (best_offsets.empty() || peak < best) {
      best = peak;
      best_offsets = offsets;
    }
  }
  for (TensorId id : planned) tensors_[id].offset = best_offsets[id];
  plan_.peak_bytes = best;
}

void Graph::compile() {
  if (compiled_) return;
  const auto t0 = std::chrono::steady_clock::now();
  plan_memory();
  const DeviceInfo& info = device_->info();
  if (plan_.peak_bytes > info.max_alloc_bytes)
    throw Error("graph: activations need " + std::to_string(plan_.peak_bytes >> 20) +
                " MiB at once but " + info.name + " allows buffers of at most " +
                std::to_string(info.max_alloc_bytes >> 20) + " MiB");
  if (plan_.peak_bytes > 0) {
    // On CPU devices the arena is host memory; CL_MEM_ALLOC_HOST_PTR makes the driver allocate
    // it now, so that a shortage is this error rather than a failure inside a later enqueue
    // (PoCL 3.1 allocates plain buffers lazily and aborts when that allocation fails).
    const cl_mem_flags flags = CL_MEM_READ_WRITE | (device_->is_cpu() ? CL_MEM_ALLOC_HOST_PTR : 0);
    arena_ = cl_try("allocating the " + std::to_string(plan_.peak_bytes >> 20) +
                        " MiB activation arena (a smaller input, --tile or --max-mem needs less)",
                    [&] { return cl::Buffer(device_->context(), flags, plan_.peak_bytes); });
    for (TensorDesc& t : tensors_) {
      if (t.is_external || t.view_of != kNoTensor) continue;
      cl_buffer_region region{t.offset, t.bytes()};
      t.buffer = cl_try("creating the sub-buffer of tensor '" + t.name + "'", [&] {
        return arena_.createSubBuffer(CL_MEM_READ_WRITE, CL_BUFFER_CREATE_TYPE_REGION, &region);
      });
    }
  }
  for (TensorDesc& v : tensors_) {
    if (v.view_of == kNoTensor) continue;
    const TensorDesc& r = tensors_[v.view_of];
    v.first_use = r.first_use;
    v.last_use = r.last_use;
    v.offset = r.offset + v.view_offset;
    if (v.view_offset == 0 && v.bytes() == r.bytes()) {
      v.buffer = r.buffer;
      continue;
    }
    if (v.view_offset % info.base_addr_align_bytes)
      throw Error("graph: view '" + v.name + "' starts at byte " + std::to_string(v.view_offset) +
                  " of '" + r.name + "', not a multiple of the " +
                  std::to_string(info.base_addr_align_bytes) + "-byte alignment of " + info.name);
    cl_buffer_region region{v.view_offset, v.bytes()};
    cl::Buffer base = r.buffer;
    v.buffer = cl_try("creating the view '" + v.name + "'", [&] {
      // Sub-buffers of sub-buffers are not allowed: views of arena tensors cut the arena.
      if (!r.is_external) {
        cl_buffer_region full{r.offset + v.view_offset, v.bytes()};
        return arena_.createSubBuffer(CL_MEM_READ_WRITE, CL_BUFFER_CREATE_TYPE_REGION, &full);
      }
      return base.createSubBuffer(CL_MEM_READ_WRITE, CL_BUFFER_CREATE_TYPE_REGION, &region);
    });
  }
  kernels_.clear();
  kernels_.reserve(nodes_.size());
  const std::string storage_option = options_.storage == DType::F16 ? " -DWAFT_HALF" : "";
  for (const NodeDesc& n : nodes_) {
    // A tensor of the other element type would be read as garbage, not fail: refuse it here.
    for (size_t i = 0; i < n.args.size(); ++i) {
      const Arg& a = n.args[i];
      if (!a.is_tensor()) continue;
      const DType want = a.f32 ? DType::F32 : options_.storage;
      const TensorDesc& t = tensors_[a.tensor];
      if (t.dtype != want)
        throw Error("graph: node '" + n.name + "' (" + n.family + "/" + n.kernel + ") argument " +
                    std::to_string(i) + " is a " + dtype_name(want) + " tensor, '" + t.name +
                    "' is " + dtype_name(t.dtype));
    }
    const cl::Program& program = device_->programs().get(n.family, n.options + storage_option);
    cl::Kernel k = cl_try("creating kernel " + n.kernel + " of kernels/" + n.family + ".cl",
                          [&] { return cl::Kernel(program, n.kernel.c_str()); });
    check_kernel_limits(n, k, device_->info());
    for (size_t i = 0; i < n.args.size(); ++i) {
      const Arg& a = n.args[i];
      const cl_uint idx = static_cast<cl_uint>(i);
      cl_try(
          "setting argument " + std::to_string(i) + " of node '" + n.name + "' (" + n.kernel + ")",
          [&] {
            switch (a.kind) {
              case Arg::Kind::In:
              case Arg::Kind::Out:
              case Arg::Kind::InOut:
                k.setArg(idx, tensors_[a.tensor].buffer);
                break;
              case Arg::Kind::Int:
                k.setArg(idx, static_cast<cl_int>(a.i));
                break;
              case Arg::Kind::Float:
                k.setArg(idx, static_cast<cl_float>(a.f));
                break;
              case Arg::Kind::Local:
                k.setArg(idx, cl::Local(a.local_bytes));
                break;
            }
          });
    }
    kernels_.push_back(std::move(k));
  }
  events_.assign(nodes_.size(), cl::Event());
  compiled_ = true;
  compile_seconds_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

void Graph::write(TensorId t, const std::vector<float>& data) {
  if (!compiled_) compile();
  TensorDesc& d = tensors_.at(check(t));
  if (data.size() != d.shape.numel())
    throw Error("graph: writing " + std::to_string(data.size()) + " values into tensor '" + d.name +
                "' of shape " + d.shape.str());
  if (d.dtype == DType::F16) {
    const std::vector<uint16_t> half = float_to_half(data);
    cl_try("writing tensor '" + d.name + "'", [&] {
      device_->queue().enqueueWriteBuffer(d.buffer, CL_TRUE, 0, d.bytes(), half.data());
    });
    return;
  }
  cl_try("writing tensor '" + d.name + "'", [&] {
    device_->queue().enqueueWriteBuffer(d.buffer, CL_TRUE, 0, d.bytes(), data.data());
  });
}

void Graph::write_async(TensorId t, const float* data) {
  if (!compiled_) compile();
  TensorDesc& d = tensors_.at(check(t));
  const void* src = data;
  if (d.dtype == DType::F16) {
    // The queue may still be reading the previous staging copy of t: wait before replacing it.
    std::vector<uint16_t>& half = staging_[t];
    if (!half.empty()) finish();
    half.resize(d.shape.numel());
    float_to_half(data, half.size(), half.data());
    src = half.data();
  }
  cl_try("writing tensor '" + d.name + "'",
         [&] { device_->queue().enqueueWriteBuffer(d.buffer, CL_FALSE, 0, d.bytes(), src); });
}

std::vector<float> Graph::read(TensorId t) {
  if (!compiled_) throw Error("graph: read() before compile()");
  TensorDesc& d = tensors_.at(check(t));
  std::vector<float> out(d.shape.numel());
  if (d.dtype == DType::F16) {
    std::vector<uint16_t> half(out.size());
    cl_try("reading tensor '" + d.name + "'", [&] {
      device_->queue().enqueueReadBuffer(d.buffer, CL_TRUE, 0, d.bytes(), half.data());
    });
    half_to_float(half.data(), half.size(), out.data());
    return out;
  }
  cl_try("reading tensor '" + d.name + "'",
         [&] { device_->queue().enqueueReadBuffer(d.buffer, CL_TRUE, 0, d.bytes(), out.data()); });
  return out;
}

void Graph::enqueue() {
  enqueue(0, nodes_.size());
}

void Graph::enqueue(size_t first, size_t last) {
  if (!compiled_) compile();
  if (first > last || last > nodes_.size())
    throw Error("graph: node range [" + std::to_string(first) + ", " + std::to_string(last) +
                ") outside the " + std::to_string(nodes_.size()) + " nodes");
  cl::CommandQueue& q = device_->queue();
  // A run starts at node 0: nodes left out of this run report no time.
  if (first == 0) ran_nodes_.assign(nodes_.size(), 0);
  for (size_t i = first; i < last; ++i) {
    ran_nodes_[i] = 1;
    const NodeDesc& n = nodes_[i];
    auto range = [](const std::vector<size_t>& v) {
      if (v.empty()) return cl::NullRange;
      if (v.size() == 1) return cl::NDRange(v[0]);
      if (v.size() == 2) return cl::NDRange(v[0], v[1]);
      return cl::NDRange(v[0], v[1], v[2]);
    };
    // The hot path: the error text is only built when the enqueue fails.
    try {
      q.enqueueNDRangeKernel(kernels_[i], cl::NullRange, range(n.global), range(n.local), nullptr,
                             options_.profile ? &events_[i] : nullptr);
    } catch (const cl::Error& e) {
      throw Error("enqueueing node '" + n.name + "' (" + n.family + "/" + n.kernel +
                      "): " + e.what() + " returned " + cl_error_name(e.err()),
                  e.err());
    }
  }
  ran_ = true;
}

void Graph::finish() {
  cl_try("waiting for the graph to finish", [&] { device_->queue().finish(); });
}

std::vector<NodeTiming> Graph::node_timings() const {
  std::vector<NodeTiming> out;
  if (!options_.profile || !ran_) return out;
  for (size_t i = 0; i < nodes_.size(); ++i) {
    if (i >= ran_nodes_.size() || !ran_nodes_[i]) continue;
    NodeTiming t{i, nodes_[i].name, nodes_[i].family, 0, nodes_[i].flops};
    cl_try("reading the profile of node '" + nodes_[i].name + "'", [&] {
      const cl_ulong s = events_[i].getProfilingInfo<CL_PROFILING_COMMAND_START>();
      const cl_ulong e = events_[i].getProfilingInfo<CL_PROFILING_COMMAND_END>();
      t.ms = static_cast<double>(e - s) * 1e-6;
    });
    out.push_back(std::move(t));
  }
  return out;
}

std::vector<FamilyTiming> Graph::family_timings() const {
  std::map<std::string, FamilyTiming> by;
  for (const NodeTiming& n : node_timings()) {
    FamilyTiming& f = by[n.family];
    f.family = n.family;
    f.ms += n.ms;
    f.flops += n.flops;
    ++f.launches;
  }
  std::vector<FamilyTiming> out;
  for (auto& [k, v] : by) out.push_back(v);
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.ms > b.ms; });
  return out;
}

double Graph::node_bytes(size_t i) const {
  double bytes = 0;
  for (const Arg& a : nodes_.at(i).args) {
    if (!a.is_tensor()) continue;
    bytes += double(desc(a.tensor).bytes()) * (a.kind == Arg::Kind::InOut ? 2 : 1);
  }
  return bytes;
}

bool Graph::share_memory(TensorId a, TensorId b) const {
  const TensorDesc& x = desc(a);
  const TensorDesc& y = desc(b);
  if (x.is_external || y.is_external || !compiled_) return false;
  if (x.view_of == b || y.view_of == a || (x.view_of != kNoTensor && x.view_of == y.view_of))
    return false;  // a view and its base share bytes by construction
  return x.offset < y.offset + y.bytes() && y.offset < x.offset + x.bytes();
}

}  // namespace waft
