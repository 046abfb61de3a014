#include "host/pickle.hpp"

#include <algorithm>
#include <cstring>
#include <unordered_map>

#include "host/error.hpp"

namespace waft {

namespace {

// Refuse absurd inputs early rather than allocate on a hostile file's say-so.
constexpr size_t kMaxStack = 1 << 24;
constexpr size_t kMaxMemo = 1 << 24;
constexpr uint64_t kMaxString = 1ull << 30;
// Every opcode may create a value of about 250 bytes: without a cap a small compressed data.pkl
// of repeated one-byte opcodes would ask for hundreds of GB. The official checkpoints need a few
// hundred thousand at most (the tiny-s fixture: 24 thousand opcodes in all).
constexpr size_t kMaxValues = 1 << 22;

const std::vector<std::string> kAllowed = {
    "collections.OrderedDict",
    "torch._utils._rebuild_tensor_v2",
    "torch._utils._rebuild_tensor",
    "torch._utils._rebuild_parameter",
    "torch.FloatStorage",
    "torch.HalfStorage",
    "torch.BFloat16Storage",
    "torch.DoubleStorage",
    "torch.LongStorage",
    "torch.IntStorage",
    "torch.ShortStorage",
    "torch.CharStorage",
    "torch.ByteStorage",
    "torch.BoolStorage",
};

class Unpickler {
 public:
  Unpickler(const uint8_t* d, size_t n, PickleDocument& doc) : d_(d), n_(n), doc_(doc) {}

  PyRef make(PyValue::Kind k) {
    if (++made_ > kMaxValues) fail(pos_, "more than " + std::to_string(kMaxValues) + " values");
    PyValue* v = doc_.make();
    v->kind = k;
    return v;
  }

  PyRef run() {
    for (;;) {
      const size_t at = pos_;
      const uint8_t op = u8();
      switch (op) {
        case 0x80:
          u8();
          break;  // PROTO
        case 0x95:
          skip(8);
          break;     // FRAME (length only)
        case '.': {  // STOP
          if (stack_.empty()) fail(at, "STOP with an empty stack");
          return stack_.back();
        }
        case '(':
          marks_.push_back(stack_.size());
          break;  // MARK
        case 'N':
          push(make(PyValue::Kind::None));
          break;
        case 0x88:
          push_bool(true);
          break;  // NEWTRUE
        case 0x89:
          push_bool(false);
          break;  // NEWFALSE
        case 'K':
          push_int(u8());
          break;  // BININT1
        case 'M':
          push_int(u16());
          break;  // BININT2
        case 'J':
          push_int(static_cast<int32_t>(u32()));
          break;      // BININT
        case 0x8a: {  // LONG1
          const size_t len = u8();
          push_int(little_signed(len, at));
          break;
        }
        case 'G': {  // BINFLOAT (big-endian double)
          uint64_t b = 0;
          for (int k = 0; k < 8; ++k) b = (b << 8) | u8();
          double x;
          std::memcpy(&x, &b, 8);
          auto v = make(PyValue::Kind::Float);
          v->f = x;
          push(v);
          break;
        }
        case 'X':
          push_str(PyValue::Kind::String, u32());
          break;  // BINUNICODE
        case 0x8c:
          push_str(PyValue::Kind::String, u8());
          break;  // SHORT_BINUNICODE
        case 0x8d:
          push_str(PyValue::Kind::String, u64());
          break;  // BINUNICODE8
        case 'B':
          push_str(PyValue::Kind::Bytes, u32());
          break;  // BINBYTES
        case 'C':
          push_str(PyValue::Kind::Bytes, u8());
          break;  // SHORT_BINBYTES
        case 0x8e:
          push_str(PyValue::Kind::Bytes, u64());
          break;  // BINBYTES8
        case ')':
          push(make(PyValue::Kind::Tuple));
          break;  // EMPTY_TUPLE
        case 0x85:
          tuple_n(1, at);
          break;  // TUPLE1
        case 0x86:
          tuple_n(2, at);
          break;  // TUPLE2
        case 0x87:
          tuple_n(3, at);
          break;     // TUPLE3
        case 't': {  // TUPLE
          auto v = make(PyValue::Kind::Tuple);
          v->items = pop_mark(at);
          push(v);
          break;
        }
        case ']':
          push(make(PyValue::Kind::List));
          break;     // EMPTY_LIST
        case 'l': {  // LIST
          auto v = make(PyValue::Kind::List);
          v->items = pop_mark(at);
          push(v);
          break;
        }
        case '}':
          push(make(PyValue::Kind::Dict));
          break;     // EMPTY_DICT
        case 'd': {  // DICT
          auto items = pop_mark(at);
          auto v = make(PyValue::Kind::Dict);
          set_items(*v, items, at);
          push(v);
          break;
        }
        case 'a': {  // APPEND
          PyRef x = pop(at);
          PyRef& list = top(at);
          if (list->kind != PyValue::Kind::List) fail(at, "APPEND to a non-list");
          list->items.push_back(x);
          break;
        }
        case 'e': {  // APPENDS
          auto items = pop_mark(at);
          PyRef& list = top(at);
          if (list->kind != PyValue::Kind::List) fail(at, "APPENDS to a non-list");
          list->items.insert(list->items.end(), items.begin(), items.end());
          break;
        }
        case 's': {  // SETITEM
          PyRef v = pop(at), k = pop(at);
          PyRef& dict = top(at);
          if (dict->kind != PyValue::Kind::Dict) fail(at, "SETITEM on a non-dict");
          dict->dict.emplace_back(k, v);
          break;
        }
        case 'u': {  // SETITEMS
          auto items = pop_mark(at);
          PyRef& dict = top(at);
          if (dict->kind != PyValue::Kind::Dict) fail(at, "SETITEMS on a non-dict");
          set_items(*dict, items, at);
          break;
        }
        case 'q':
          memo_put(u8(), at);
          break;  // BINPUT
        case 'r':
          memo_put(u32(), at);
          break;  // LONG_BINPUT
        case 0x94:
          memo_put(memo_.size(), at);
          break;  // MEMOIZE
        case 'h':
          memo_get(u8(), at);
          break;  // BINGET
        case 'j':
          memo_get(u32(), at);
          break;     // LONG_BINGET
        case 'c': {  // GLOBAL "module\nname\n"
          const std::string module = line(at), name = line(at);
          push(global(module, name, at));
          break;
        }
        case 0x93: {  // STACK_GLOBAL
          PyRef name = pop(at), module = pop(at);
          if (name->kind != PyValue::Kind::String || module->kind != PyValue::Kind::String)
            fail(at, "STACK_GLOBAL needs two strings");
          push(global(module->s, name->s, at));
          break;
        }
        case 'Q': {  // BINPERSID
          PyRef pid = pop(at);
          push(persistent(*pid, at));
          break;
        }
        case 'R': {  // REDUCE
          PyRef args = pop(at), fn = pop(at);
          push(reduce(*fn, *args, at));
          break;
        }
        case 'b': {  // BUILD: state for an object; dicts (OrderedDict._metadata) keep none of it
          pop(at);
          top(at);
          break;
        }
        case '0':
          pop(at);
          break;  // POP
        case '1':
          pop_mark(at);
          break;  // POP_MARK
        case '2':
          push(top(at));
          break;  // DUP
        default: {
          char buf[8];
          std::snprintf(buf, sizeof buf, "0x%02x", op);
          fail(at, std::string("unsupported pickle opcode ") + buf +
                       " (only plain data and allow-listed globals are accepted)");
        }
      }
    }
  }

 private:
  [[noreturn]] void fail(size_t at, const std::string& what) const {
    throw Error("pickle: " + what + " at byte " + std::to_string(at));
  }
  void need(size_t k) const {
    if (k > n_ - pos_) fail(pos_, "truncated data");
  }
  uint8_t u8() {
    need(1);
    return d_[pos_++];
  }
  uint32_t u16() {
    need(2);
    const uint32_t v = d_[pos_] | (uint32_t(d_[pos_ + 1]) << 8);
    pos_ += 2;
    return v;
  }
  uint32_t u32() {
    need(4);
    uint32_t v = 0;
    for (int k = 3; k >= 0; --k) v = (v << 8) | d_[pos_ + k];
    pos_ += 4;
    return v;
  }
  uint64_t u64() {
    need(8);
    uint64_t v = 0;
    for (int k = 7; k >= 0; --k) v = (v << 8) | d_[pos_ + k];
    pos_ += 8;
    return v;
  }
  void skip(size_t k) {
    need(k);
    pos_ += k;
  }
  int64_t little_signed(size_t len, size_t at) {
    if (len > 8) fail(at, "LONG1 wider than 64 bits");
    need(len);
    uint64_t v = 0;
    for (size_t k = 0; k < len; ++k) v |= uint64_t(d_[pos_ + k]) << (8 * k);
    if (len > 0 && len < 8 && (d_[pos_ + len - 1] & 0x80)) v |= ~uint64_t(0) << (8 * len);
    pos_ += len;
    return static_cast<int64_t>(v);
  }
  std::string line(size_t at) {
    const size_t start = pos_;
    while (pos_ < n_ && d_[pos_] != '\n') ++pos_;
    if (pos_ >= n_) fail(at, "unterminated GLOBAL");
    std::string s(reinterpret_cast<const char*>(d_ + start), pos_ - start);
    ++pos_;
    return s;
  }
  void push(PyRef v) {
    if (stack_.size() >= kMaxStack) fail(pos_, "stack too deep");
    stack_.push_back(std::move(v));
  }
  void push_bool(bool b) {
    auto v = make(PyValue::Kind::Bool);
    v->i = b;
    push(v);
  }
  void push_int(int64_t x) {
    auto v = make(PyValue::Kind::Int);
    v->i = x;
    push(v);
  }
  void push_str(PyValue::Kind k, uint64_t len) {
    if (len > kMaxString) fail(pos_, "string of " + std::to_string(len) + " bytes");
    need(len);
    auto v = make(k);
    v->s.assign(reinterpret_cast<const char*>(d_ + pos_), len);
    pos_ += len;
    push(v);
  }
  PyRef pop(size_t at) {
    if (stack_.empty() || (!marks_.empty() && stack_.size() <= marks_.back()))
      fail(at, "stack underflow");
    PyRef v = stack_.back();
    stack_.pop_back();
    return v;
  }
  PyRef& top(size_t at) {
    if (stack_.empty()) fail(at, "stack underflow");
    return stack_.back();
  }
  std::vector<PyRef> pop_mark(size_t at) {
    if (marks_.empty()) fail(at, "no MARK");
    const size_t m = marks_.back();
    marks_.pop_back();
    if (m > stack_.size()) fail(at, "corrupt MARK");
    std::vector<PyRef> items(stack_.begin() + m, stack_.end());
    stack_.resize(m);
    return items;
  }
  void tuple_n(size_t k, size_t at) {
    auto v = make(PyValue::Kind::Tuple);
    v->items.resize(k);
    for (size_t j = k; j-- > 0;) v->items[j] = pop(at);
    push(v);
  }
  void set_items(PyValue& dict, const std::vector<PyRef>& items, size_t at) {
    if (items.size() % 2) fail(at, "odd number of dict items");
    for (size_t j = 0; j < items.size(); j += 2) dict.dict.emplace_back(items[j], items[j + 1]);
  }
  // A map, not a vector (as Python's memo dict): a pickle may name memo index 2^32-1 without
  // storing that many; MEMOIZE uses the entry count, as Python does.
  void memo_put(size_t idx, size_t at) {
    if (memo_.size() >= kMaxMemo && !memo_.count(idx)) fail(at, "too many memo entries");
    memo_[idx] = top(at);
  }
  void memo_get(size_t idx, size_t at) {
    auto it = memo_.find(idx);
    if (it == memo_.end()) fail(at, "memo index " + std::to_string(idx) + " unset");
    push(it->second);
  }
  PyRef global(const std::string& module, const std::string& name, size_t at) {
    const std::string full = module + "." + name;
    if (std::find(kAllowed.begin(), kAllowed.end(), full) == kAllowed.end())
      fail(at, "refusing global '" + full +
                   "': not a tensor, storage or OrderedDict (a checkpoint needs nothing else; "
                   "this file may run code under torch.load)");
    auto v = make(PyValue::Kind::Global);
    v->s = full;
    return v;
  }
  // torch's zip format: persistent id ('storage', <StorageType>, key, location, numel).
  PyRef persistent(const PyValue& pid, size_t at) {
    if (pid.kind != PyValue::Kind::Tuple || pid.items.size() != 5 ||
        pid.items[0]->kind != PyValue::Kind::String || pid.items[0]->s != "storage" ||
        pid.items[1]->kind != PyValue::Kind::Global ||
        pid.items[2]->kind != PyValue::Kind::String || pid.items[4]->kind != PyValue::Kind::Int)
      fail(at, "persistent id is not ('storage', type, key, location, numel)");
    const std::string& type = pid.items[1]->s;
    if (type.rfind("torch.", 0) != 0 || type.size() < 13 ||
        type.compare(type.size() - 7, 7, "Storage") != 0)
      fail(at, "persistent id names '" + type + "', not a storage type");
    if (pid.items[4]->i < 0) fail(at, "negative storage size");
    auto v = make(PyValue::Kind::Storage);
    v->tensor.storage_type = type.substr(6);
    v->tensor.storage_key = pid.items[2]->s;
    v->tensor.storage_numel = pid.items[4]->i;
    return v;
  }
  static std::vector<int64_t> int_tuple(const PyValue& t, const char* what, size_t at,
                                        const Unpickler& self) {
    if (t.kind != PyValue::Kind::Tuple) self.fail(at, std::string(what) + " is not a tuple");
    std::vector<int64_t> out;
    for (const auto& x : t.items) {
      if (x->kind != PyValue::Kind::Int || x->i < 0)
        self.fail(at, std::string(what) + " holds a non-integer or negative value");
      out.push_back(x->i);
    }
    return out;
  }
  PyRef reduce(const PyValue& fn, const PyValue& args, size_t at) {
    if (fn.kind != PyValue::Kind::Global) fail(at, "REDUCE of a non-callable");
    if (args.kind != PyValue::Kind::Tuple) fail(at, "REDUCE arguments are not a tuple");
    const auto& a = args.items;
    if (fn.s == "collections.OrderedDict") return make(PyValue::Kind::Dict);
    if (fn.s == "torch._utils._rebuild_parameter") {
      if (a.empty() || a[0]->kind != PyValue::Kind::Tensor)
        fail(at, "_rebuild_parameter without a tensor");
      return a[0];
    }
    if (fn.s == "torch._utils._rebuild_tensor_v2" || fn.s == "torch._utils._rebuild_tensor") {
      if (a.size() < 4 || a[0]->kind != PyValue::Kind::Storage || a[1]->kind != PyValue::Kind::Int)
        fail(at, "malformed " + fn.s + " arguments");
      auto t = make(PyValue::Kind::Tensor);
      t->tensor = a[0]->tensor;
      t->tensor.offset = a[1]->i;
      t->tensor.shape = int_tuple(*a[2], "tensor size", at, *this);
      t->tensor.stride = int_tuple(*a[3], "tensor stride", at, *this);
      if (t->tensor.offset < 0 || t->tensor.shape.size() != t->tensor.stride.size())
        fail(at, "tensor offset/size/stride disagree");
      return t;
    }
    fail(at, "'" + fn.s + "' cannot be called");
  }

  const uint8_t* d_;
  size_t n_;
  size_t made_ = 0;
  size_t pos_ = 0;
  std::vector<PyRef> stack_;
  std::vector<size_t> marks_;
  std::unordered_map<size_t, PyRef> memo_;
  PickleDocument& doc_;
};

}  // namespace

const char* PyValue::kind_name() const {
  static const char* names[] = {"None",  "bool", "int",  "float",  "str",     "bytes",
                                "tuple", "list", "dict", "global", "storage", "tensor"};
  return names[static_cast<int>(kind)];
}

const PyValue* PyValue::get(const std::string& key) const {
  if (kind != Kind::Dict) return nullptr;
  for (const auto& [k, v] : dict)
    if (k->kind == Kind::String && k->s == key) return v;
  return nullptr;
}

PyValue* PickleDocument::make() {
  values_.push_back(std::make_unique<PyValue>());
  return values_.back().get();
}

std::unique_ptr<PickleDocument> unpickle(const uint8_t* data, size_t size) {
  auto doc = std::make_unique<PickleDocument>();
  doc->set_root(Unpickler(data, size, *doc).run());
  return doc;
}

const std::vector<std::string>& pickle_allowed_globals() {
  return kAllowed;
}

}  // namespace waft
