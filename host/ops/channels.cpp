#include "host/ops/channels.hpp"

#include <algorithm>
#include <climits>

namespace waft::ops {

namespace {
constexpr size_t kGroup = 64;  // fixed: PoCL compiles one work-group function per local size
}

void require_int_range(size_t elements, const std::string& op, const std::string& name) {
  require(elements <= static_cast<size_t>(INT_MAX), op, name,
          std::to_string(elements) + " elements exceed the kernels' 32-bit indices");
}

int checked_range(const ChannelRange& r, int channels, const std::string& op,
                  const std::string& name, const std::string& what) {
  const int count = r.resolve(channels);
  require(r.offset >= 0 && count > 0 && r.offset + count <= channels, op, name,
          what + " channels [" + std::to_string(r.offset) + ", " +
              std::to_string(r.offset + count) + ") do not fit in " + std::to_string(channels) +
              " channels");
  return count;
}

void copy_channels(Graph& g, const std::string& name, TensorId src, ChannelRange r, TensorId dst,
                   int dst_offset) {
  const Shape ss = g.shape(src), ds = g.shape(dst);
  const int count = checked_range(r, ss.c, "copy_channels", name, "source");
  require(ss.n == ds.n && ss.h == ds.h && ss.w == ds.w, "copy_channels", name,
          "source " + ss.str() + " and destination " + ds.str() + " differ in pixels");
  checked_range({dst_offset, count}, ds.c, "copy_channels", name, "destination");
  require(src != dst, "copy_channels", name, "source and destination are the same tensor");
  require_int_range(std::max(ss.numel(), ds.numel()), "copy_channels", name);
  const int pixels = static_cast<int>(ss.pixels());
  const bool cpu = g.tuning().conv == KernelStyle::CPU;
  NodeDesc node;
  node.name = name;
  node.family = "channels";
  node.kernel = cpu ? "copy_channels_cpu" : "copy_channels_gpu";
  node.args = {Arg::in(src),  Arg::integer(r.offset),   Arg::integer(ss.c), Arg::integer(count),
               Arg::out(dst), Arg::integer(dst_offset), Arg::integer(ds.c), Arg::integer(pixels)};
  const size_t items = cpu ? size_t(pixels) : size_t(pixels) * count;
  node.global = {round_up(items, kGroup)};
  node.local = {kGroup};
  g.add_node(std::move(node));
}

TensorId slice_channels(Graph& g, const std::string& name, TensorId src, int offset, int count) {
  Shape s = g.shape(src);
  checked_range({offset, count}, s.c, "slice_channels", name, "source");
  s.c = count;
  const TensorId y = g.tensor(name, s);
  copy_channels(g, name, src, {offset, count}, y, 0);
  return y;
}

TensorId concat_channels(Graph& g, const std::string& name, const std::vector<TensorId>& parts) {
  require(!parts.empty(), "concat_channels", name, "nothing to concatenate");
  Shape s = g.shape(parts[0]);
  s.c = 0;
  for (TensorId t : parts) s.c += g.shape(t).c;
  const TensorId y = g.tensor(name, s);
  int offset = 0;
  for (size_t i = 0; i < parts.size(); ++i) {
    copy_channels(g, name + "." + std::to_string(i), parts[i], {}, y, offset);
    offset += g.shape(parts[i]).c;
  }
  return y;
}

}  // namespace waft::ops
