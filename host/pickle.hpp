// A restricted unpickler for PyTorch checkpoints. It understands the opcodes torch.save emits
// (protocols 2 to 5) and builds plain values; it never runs code. Globals are resolved against
// an allow-list (OrderedDict, torch's tensor/parameter rebuild functions and storage types);
// any other global is refused with an error that names it.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace waft {

struct PyValue;
// Values point at each other with plain pointers into one arena owned by the PickleDocument:
// a hostile pickle can build cycles (a list appended to itself), which reference counting
// would leak.
using PyRef = PyValue*;

// A tensor as described by the pickle: which storage, its element type, and the view into it.
struct PickledTensor {
  std::string storage_key;   // file name under <archive>/data/
  std::string storage_type;  // "FloatStorage", "HalfStorage", "BFloat16Storage", ...
  int64_t storage_numel = 0;
  int64_t offset = 0;  // in elements
  std::vector<int64_t> shape, stride;
};

struct PyValue {
  enum class Kind {
    None,
    Bool,
    Int,
    Float,
    String,
    Bytes,
    Tuple,
    List,
    Dict,
    Global,
    Storage,
    Tensor
  };
  Kind kind = Kind::None;
  int64_t i = 0;
  double f = 0;
  std::string s;                              // String, Bytes; Global: "module.name"
  std::vector<PyRef> items;                   // Tuple, List
  std::vector<std::pair<PyRef, PyRef>> dict;  // Dict, in insertion order
  PickledTensor tensor;                       // Storage (key/type/numel) and Tensor

  const char* kind_name() const;
  // Dict lookup by string key; nullptr when absent or not a dict.
  const PyValue* get(const std::string& key) const;
};

// Every value of one unpickled file; root() is what STOP returned.
class PickleDocument {
 public:
  const PyValue& root() const { return *root_; }
  PyValue* make();
  void set_root(PyValue* r) { root_ = r; }

 private:
  std::vector<std::unique_ptr<PyValue>> values_;
  PyValue* root_ = nullptr;
};

// Parses a pickle. Throws waft::Error naming the offending opcode or global and its offset.
std::unique_ptr<PickleDocument> unpickle(const uint8_t* data, size_t size);

// The globals the unpickler accepts, as "module.name".
const std::vector<std::string>& pickle_allowed_globals();

}  // namespace waft
