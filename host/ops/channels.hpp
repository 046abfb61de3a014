// Channel-range copies between channels-last tensors (kernels/channels.cl): the concatenation
// fallback for producers that cannot write at a channel offset themselves, and channel slices.
// The variant follows Tuning::conv (CPU: a work-item per pixel, vectorised over channels;
// Tiled/GPU: a work-item per element).
#pragma once

#include <vector>

#include "host/ops/op_util.hpp"

namespace waft::ops {

// Channels [offset, offset + count) of a tensor; count < 0 means "to the last channel".
struct ChannelRange {
  int offset = 0;
  int count = -1;
  // The count for a tensor of `channels` channels (validated by the launchers).
  int resolve(int channels) const { return count < 0 ? channels - offset : count; }
};

// The kernels of these families index elements with 32-bit ints: refuses launches over more
// than INT_MAX work-items or elements (a clear error instead of wrapped indices).
void require_int_range(size_t elements, const std::string& op, const std::string& name);

// Checks that `r` lies inside `channels` and returns its resolved count.
int checked_range(const ChannelRange& r, int channels, const std::string& op,
                  const std::string& name, const std::string& what);

// dst[p, dst_offset + j] = src[p, r.offset + j]; src and dst have the same N, H, W. The other
// channels of dst keep their values.
void copy_channels(Graph& g, const std::string& name, TensorId src, ChannelRange r, TensorId dst,
                   int dst_offset);

// A new tensor holding channels [offset, offset + count) of src.
TensorId slice_channels(Graph& g, const std::string& name, TensorId src, int offset, int count);

// A new tensor, the channel concatenation of `parts` in order (one copy launch per part).
TensorId concat_channels(Graph& g, const std::string& name, const std::vector<TensorId>& parts);

}  // namespace waft::ops
