#include "host/weights.hpp"

#include <zip.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#include "host/atomic_file.hpp"
#include "host/error.hpp"
#include "host/pickle.hpp"

namespace waft {

namespace {

// No single weight tensor of the supported models comes near this; a file claiming more is
// corrupt or hostile, and is refused before anything is allocated.
constexpr uint64_t kMaxTensorBytes = 8ull << 30;
constexpr uint64_t kMaxHeaderBytes = 100ull << 20;

size_t dtype_size(const std::string& d) {
  if (d == "F32" || d == "I32") return 4;
  if (d == "F16" || d == "BF16" || d == "I16") return 2;
  if (d == "F64" || d == "I64") return 8;
  if (d == "I8" || d == "U8" || d == "BOOL") return 1;
  return 0;
}

std::string storage_dtype(const std::string& storage) {
  static const std::map<std::string, std::string> m = {
      {"FloatStorage", "F32"},  {"HalfStorage", "F16"}, {"BFloat16Storage", "BF16"},
      {"DoubleStorage", "F64"}, {"LongStorage", "I64"}, {"IntStorage", "I32"},
      {"ShortStorage", "I16"},  {"CharStorage", "I8"},  {"ByteStorage", "U8"},
      {"BoolStorage", "BOOL"}};
  auto it = m.find(storage);
  return it == m.end() ? std::string() : it->second;
}

bool is_float(const std::string& d) {
  return d == "F32" || d == "F16" || d == "BF16" || d == "F64";
}

float element_to_float(const uint8_t* p, const std::string& d) {
  if (d == "F32") {
    float f;
    std::memcpy(&f, p, 4);
    return f;
  }
  if (d == "F64") {
    double x;
    std::memcpy(&x, p, 8);
    return static_cast<float>(x);
  }
  uint16_t h;
  std::memcpy(&h, p, 2);
  return d == "F16" ? half_to_float(h) : bfloat16_to_float(h);
}

// Multiplies dimensions with overflow and sanity checks.
uint64_t checked_numel(const std::vector<int64_t>& shape, const std::string& what) {
  uint64_t n = 1;
  for (int64_t s : shape) {
    if (s < 0) throw Error(what + ": negative dimension");
    if (s != 0 && n > kMaxTensorBytes / static_cast<uint64_t>(s))
      throw Error(what + ": claims an absurd size (" + std::to_string(s) + " x " +
                  std::to_string(n) + " elements)");
    n *= static_cast<uint64_t>(s);
  }
  return n;
}

struct ZipCloser {
  void operator()(zip_t* z) const { zip_discard(z); }
};
struct ZipFileCloser {
  void operator()(zip_file_t* f) const { zip_fclose(f); }
};

std::vector<uint8_t> read_entry(zip_t* z, zip_int64_t index, const std::string& path,
                                const std::string& name, uint64_t expect_at_least = 0) {
  zip_stat_t st;
  zip_stat_init(&st);
  if (zip_stat_index(z, index, 0, &st) != 0 || !(st.valid & ZIP_STAT_SIZE))
    throw Error(path + ": cannot stat archive entry " + name);
  if (st.size > kMaxTensorBytes) throw Error(path + ": archive entry " + name + " is too large");
  if (st.size < expect_at_least)
    throw Error(path + ": archive entry " + name + " holds " + std::to_string(st.size) +
                " bytes, the checkpoint claims " + std::to_string(expect_at_least));
  std::unique_ptr<zip_file_t, ZipFileCloser> f(zip_fopen_index(z, index, 0));
  if (!f) throw Error(path + ": cannot open archive entry " + name + ": " + zip_strerror(z));
  std::vector<uint8_t> buf(st.size);
  zip_uint64_t got = 0;
  while (got < st.size) {
    const zip_int64_t r = zip_fread(f.get(), buf.data() + got, st.size - got);
    if (r <= 0)
      throw Error(path + ": archive entry " + name + " is truncated or corrupt (" +
                  zip_file_strerror(f.get()) + ")");
    got += static_cast<zip_uint64_t>(r);
  }
  // libzip checks the entry's CRC-32 only when a read reaches the end: one more read does.
  uint8_t past_end = 0;
  const zip_int64_t r = zip_fread(f.get(), &past_end, 1);
  if (r != 0)
    throw Error(path + ": archive entry " + name + " is corrupt (" +
                (r < 0 ? std::string(zip_file_strerror(f.get())) : "longer than its stated size") +
                ")");
  return buf;
}

// Resolves the state dict inside the unpickled top-level object.
const PyValue& state_dict_of(const PyValue& top, const std::string& path) {
  if (top.kind != PyValue::Kind::Dict)
    throw Error(path + ": the checkpoint holds a " + std::string(top.kind_name()) +
                ", not a state dict");
  for (const char* key : {"model", "state_dict"})
    if (const PyValue* v = top.get(key); v && v->kind == PyValue::Kind::Dict) return *v;
  return top;
}

}  // namespace

size_t HostTensor::numel() const {
  size_t n = 1;
  for (int64_t s : shape) n *= static_cast<size_t>(s);
  return n;
}

std::string HostTensor::shape_str() const {
  std::string s = "(";
  for (size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
  return s + (shape.size() == 1 ? ",)" : ")");
}

float half_to_float(uint16_t h) {
  const uint32_t sign = (h >> 15) & 1, exp = (h >> 10) & 0x1f, mant = h & 0x3ff;
  float v;
  if (exp == 0)
    v = std::ldexp(static_cast<float>(mant), -24);
  else if (exp == 31)
    v = mant ? NAN : INFINITY;
  else
    v = std::ldexp(static_cast<float>(mant | 0x400), static_cast<int>(exp) - 25);
  return sign ? -v : v;
}

uint16_t float_to_half(float f) {
  // Round to nearest even, with overflow to infinity and gradual underflow.
  uint32_t x;
  std::memcpy(&x, &f, 4);
  const uint32_t sign = (x >> 16) & 0x8000;
  const uint32_t absx = x & 0x7fffffff;
  if (absx >= 0x7f800000)
    return static_cast<uint16_t>(sign | 0x7c00 | (absx > 0x7f800000 ? 0x200 : 0));
  if (absx >= 0x477ff000) return static_cast<uint16_t>(sign | 0x7c00);  // rounds past 65504
  if (absx < 0x38800000) {                                              // subnormal half
    const float a = std::fabs(f) * 16777216.0f;                         // units of 2^-24
    return static_cast<uint16_t>(sign | static_cast<uint32_t>(std::nearbyint(a)));
  }
  uint32_t m = absx + 0xfff + ((absx >> 13) & 1);
  return static_cast<uint16_t>(sign | ((m - 0x38000000) >> 13));
}

float bfloat16_to_float(uint16_t b) {
  const uint32_t x = static_cast<uint32_t>(b) << 16;
  float f;
  std::memcpy(&f, &x, 4);
  return f;
}

LoadedWeights load_pth(const std::string& path) {
  int err = 0;
  std::unique_ptr<zip_t, ZipCloser> z(zip_open(path.c_str(), ZIP_RDONLY | ZIP_CHECKCONS, &err));
  if (!z) {
    zip_error_t ze;
    zip_error_init_with_code(&ze, err);
    const std::string msg = zip_error_strerror(&ze);
    zip_error_fini(&ze);
    throw Error(path + ": not a readable PyTorch checkpoint (ZIP: " + msg + ")");
  }
  // The archive's top folder may have any name: find <prefix>data.pkl.
  const zip_int64_t n = zip_get_num_entries(z.get(), 0);
  std::string prefix;
  zip_int64_t pkl = -1;
  std::map<std::string, zip_int64_t> entries;
  for (zip_int64_t i = 0; i < n; ++i) {
    const char* nm = zip_get_name(z.get(), i, 0);
    if (!nm) continue;
    const std::string name(nm);
    entries[name] = i;
    const auto slash = name.find('/');
    if (pkl < 0 && slash != std::string::npos && name.substr(slash + 1) == "data.pkl") {
      pkl = i;
      prefix = name.substr(0, slash + 1);
    }
  }
  if (pkl < 0) throw Error(path + ": ZIP archive without <folder>/data.pkl: not a torch.save file");
  const std::vector<uint8_t> pickle = read_entry(z.get(), pkl, path, prefix + "data.pkl");
  std::unique_ptr<PickleDocument> doc;
  try {
    doc = unpickle(pickle.data(), pickle.size());
  } catch (const Error& e) {
    throw Error(path + ": " + e.what());
  }
  const PyValue& sd = state_dict_of(doc->root(), path);
  LoadedWeights out;
  out.format = "pth";
  std::map<std::string, std::vector<uint8_t>> storages;  // read each storage once
  for (const auto& [k, v] : sd.dict) {
    if (k->kind != PyValue::Kind::String) continue;
    if (v->kind != PyValue::Kind::Tensor) continue;  // e.g. nested metadata: not a weight
    const PickledTensor& t = v->tensor;
    const std::string what = path + ": tensor '" + k->s + "'";
    const std::string dt = storage_dtype(t.storage_type);
    if (dt.empty()) throw Error(what + " has unsupported storage type " + t.storage_type);
    HostTensor h;
    h.shape = t.shape;
    h.dtype = dt;
    const uint64_t numel = checked_numel(t.shape, what);
    if (!is_float(dt)) {
      ++out.skipped_non_float;
      out.order.push_back(k->s);
      out.tensors[k->s] = std::move(h);
      continue;
    }
    // Highest element index the view touches must lie inside the storage.
    // The last element the view reaches, with overflow checks (a huge stride must not wrap
    // round to an offset inside the storage).
    uint64_t last = static_cast<uint64_t>(t.offset);
    bool overflow = false;
    for (size_t d = 0; d < t.shape.size(); ++d) {
      if (t.shape[d] <= 0) continue;
      uint64_t span = 0;
      overflow |= __builtin_mul_overflow(static_cast<uint64_t>(t.shape[d] - 1),
                                         static_cast<uint64_t>(t.stride[d]), &span);
      overflow |= __builtin_add_overflow(last, span, &last);
    }
    if (numel > 0 && overflow)
      throw Error(what + ": offset and strides overflow (a view beyond any storage)");
    if (numel > 0 && last >= static_cast<uint64_t>(t.storage_numel))
      throw Error(what + " reaches element " + std::to_string(last) + " of a storage of " +
                  std::to_string(t.storage_numel));
    const size_t es = dtype_size(dt);
    if (static_cast<uint64_t>(t.storage_numel) > kMaxTensorBytes / es)
      throw Error(what + ": storage claims an absurd size");
    auto it = storages.find(t.storage_key);
    if (it == storages.end()) {
      const std::string entry = prefix + "data/" + t.storage_key;
      auto e = entries.find(entry);
      if (e == entries.end())
        throw Error(what + ": storage " + entry + " missing from the archive");
      it = storages
               .emplace(t.storage_key,
                        read_entry(z.get(), e->second, path, entry, t.storage_numel * es))
               .first;
    }
    const uint8_t* base = it->second.data();
    h.data.resize(numel);
    // Gather in row-major order through the strides (contiguous in practice).
    std::vector<int64_t> idx(t.shape.size(), 0);
    for (uint64_t i = 0; i < numel; ++i) {
      uint64_t off = static_cast<uint64_t>(t.offset);
      for (size_t d = 0; d < idx.size(); ++d)
        off += static_cast<uint64_t>(idx[d]) * static_cast<uint64_t>(t.stride[d]);
      h.data[i] = element_to_float(base + off * es, dt);
      for (size_t d = idx.size(); d-- > 0;) {
        if (++idx[d] < t.shape[d]) break;
        idx[d] = 0;
      }
    }
    out.order.push_back(k->s);
    out.tensors[k->s] = std::move(h);
  }
  if (out.tensors.empty()) throw Error(path + ": the checkpoint holds no tensors");
  return out;
}

LoadedWeights load_safetensors(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path + ": cannot open");
  in.seekg(0, std::ios::end);
  const uint64_t file_size = static_cast<uint64_t>(in.tellg());
  in.seekg(0);
  uint8_t lenb[8];
  if (file_size < 8 || !in.read(reinterpret_cast<char*>(lenb), 8))
    throw Error(path + ": too short for a safetensors file");
  uint64_t hlen = 0;
  for (int k = 7; k >= 0; --k) hlen = (hlen << 8) | lenb[k];
  if (hlen > kMaxHeaderBytes || hlen > file_size - 8)
    throw Error(path + ": safetensors header claims " + std::to_string(hlen) +
                " bytes, the file has " + std::to_string(file_size));
  std::string header(hlen, '\0');
  if (!in.read(header.data(), static_cast<std::streamsize>(hlen)))
    throw Error(path + ": truncated safetensors header");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(header);
  } catch (const std::exception& e) {
    throw Error(path + ": safetensors header is not valid JSON (" + e.what() + ")");
  }
  if (!j.is_object()) throw Error(path + ": safetensors header is not a JSON object");
  const uint64_t data_start = 8 + hlen, data_size = file_size - data_start;
  LoadedWeights out;
  out.format = "safetensors";
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (it.key() == "__metadata__") {
      if (!it->is_object()) throw Error(path + ": __metadata__ is not an object");
      for (auto m = it->begin(); m != it->end(); ++m) {
        if (!m->is_string()) throw Error(path + ": metadata '" + m.key() + "' is not a string");
        out.metadata[m.key()] = m->get<std::string>();
      }
      continue;
    }
    const std::string what = path + ": tensor '" + it.key() + "'";
    const auto& e = *it;
    if (!e.is_object() || !e.contains("dtype") || !e.contains("shape") ||
        !e.contains("data_offsets") || !e["dtype"].is_string() || !e["shape"].is_array() ||
        !e["data_offsets"].is_array() || e["data_offsets"].size() != 2)
      throw Error(what + ": entry needs dtype, shape and two data_offsets");
    HostTensor h;
    h.dtype = e["dtype"].get<std::string>();
    for (const auto& s : e["shape"]) {
      if (!s.is_number_integer() || s.get<int64_t>() < 0)
        throw Error(what + ": shape holds a non-integer or negative value");
      h.shape.push_back(s.get<int64_t>());
    }
    const auto& off = e["data_offsets"];
    if (!off[0].is_number_unsigned() || !off[1].is_number_unsigned())
      throw Error(what + ": data_offsets are not non-negative integers");
    const uint64_t b = off[0].get<uint64_t>(), en = off[1].get<uint64_t>();
    const size_t es = dtype_size(h.dtype);
    if (es == 0) throw Error(what + ": unknown dtype " + h.dtype);
    const uint64_t numel = checked_numel(h.shape, what);
    if (b > en || en > data_size)
      throw Error(what + ": data_offsets [" + std::to_string(b) + ", " + std::to_string(en) +
                  ") lie outside the " + std::to_string(data_size) + " data bytes");
    if (en - b != numel * es)
      throw Error(what + ": " + std::to_string(en - b) + " bytes for " + std::to_string(numel) +
                  " elements of " + h.dtype);
    if (!is_float(h.dtype)) {
      ++out.skipped_non_float;
      out.order.push_back(it.key());
      out.tensors[it.key()] = std::move(h);
      continue;
    }
    std::vector<uint8_t> raw(en - b);
    in.seekg(static_cast<std::streamoff>(data_start + b));
    if (!in.read(reinterpret_cast<char*>(raw.data()), static_cast<std::streamsize>(raw.size())))
      throw Error(what + ": truncated data");
    h.data.resize(numel);
    for (uint64_t i = 0; i < numel; ++i) h.data[i] = element_to_float(raw.data() + i * es, h.dtype);
    out.order.push_back(it.key());
    out.tensors[it.key()] = std::move(h);
  }
  return out;
}

LoadedWeights load_weights(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path + ": cannot open (" + std::strerror(errno) + ")");
  char magic[4] = {0, 0, 0, 0};
  in.read(magic, 4);
  if (in.gcount() == 4 && magic[0] == 'P' && magic[1] == 'K') return load_pth(path);
  // A safetensors file starts with its header length and then '{'.
  in.seekg(8);
  char brace = 0;
  in.get(brace);
  if (brace != '{')
    throw Error(path + ": neither a PyTorch checkpoint (ZIP) nor a .safetensors file");
  return load_safetensors(path);
}

void save_safetensors(const std::string& path, const TensorMap& tensors,
                      const std::map<std::string, std::string>& metadata, bool half) {
  nlohmann::json j = nlohmann::json::object();
  if (!metadata.empty()) j["__metadata__"] = metadata;
  uint64_t offset = 0;
  const size_t es = half ? 2 : 4;
  for (const auto& [name, t] : tensors) {
    if (t.data.empty() && t.numel() != 0) continue;  // non-float tensors are not written
    j[name] = {{"dtype", half ? "F16" : "F32"},
               {"shape", t.shape},
               {"data_offsets", {offset, offset + t.numel() * es}}};
    offset += t.numel() * es;
  }
  std::string header = j.dump();
  while ((header.size() + 8) % 8) header += ' ';  // keep the data 8-byte aligned
  write_atomically(path, "", [&](const std::string& tmp) {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw Error(path + ": cannot write (" + std::strerror(errno) + ")");
    uint64_t n = header.size();
    for (int k = 0; k < 8; ++k) out.put(static_cast<char>((n >> (8 * k)) & 0xff));
    out.write(header.data(), static_cast<std::streamsize>(header.size()));
    for (const auto& [name, t] : tensors) {
      if (t.data.empty() && t.numel() != 0) continue;
      if (half) {
        std::vector<uint16_t> h(t.data.size());
        for (size_t i = 0; i < h.size(); ++i) h[i] = float_to_half(t.data[i]);
        out.write(reinterpret_cast<const char*>(h.data()),
                  static_cast<std::streamsize>(h.size() * 2));
      } else {
        out.write(reinterpret_cast<const char*>(t.data.data()),
                  static_cast<std::streamsize>(t.data.size() * 4));
      }
    }
    if (!out) throw Error(path + ": write failed (disk full?)");
  });
}

namespace {

// Protocol-2 pickle opcodes for save_pth.
struct PickleWriter {
  std::string out;
  void op(char c) { out += c; }
  void str(const std::string& s) {
    out += 'X';
    for (int k = 0; k < 4; ++k) out += static_cast<char>((s.size() >> (8 * k)) & 0xff);
    out += s;
  }
  void integer(int64_t v) {
    if (v >= 0 && v < (int64_t(1) << 31)) {
      out += 'J';
      for (int k = 0; k < 4; ++k) out += static_cast<char>((v >> (8 * k)) & 0xff);
    } else {
      out += '\x8a';
      out += '\x08';
      for (int k = 0; k < 8; ++k) out += static_cast<char>((uint64_t(v) >> (8 * k)) & 0xff);
    }
  }
  void global(const std::string& module, const std::string& name) {
    out += "c" + module + "\n" + name + "\n";
  }
  void tuple(const std::vector<int64_t>& v) {
    op('(');
    for (int64_t x : v) integer(x);
    op('t');
  }
};

}  // namespace

void save_pth(const std::string& path, const TensorMap& tensors,
              const std::vector<std::string>& order) {
  PickleWriter p;
  p.out = "\x80\x02";
  p.op('}');
  p.str("model");
  p.global("collections", "OrderedDict");
  p.op(')');
  p.op('R');
  p.op('(');
  for (size_t i = 0; i < order.size(); ++i) {
    const HostTensor& t = tensors.at(order[i]);
    if (t.data.size() != t.numel())
      throw Error("save_pth: tensor '" + order[i] + "' has no values");
    p.str(order[i]);
    p.global("torch._utils", "_rebuild_tensor_v2");
    p.op('(');
    p.op('(');
    p.str("storage");
    p.global("torch", "FloatStorage");
    p.str(std::to_string(i));
    p.str("cpu");
    p.integer(static_cast<int64_t>(t.numel()));
    p.op('t');
    p.op('Q');
    p.integer(0);
    p.tuple(t.shape);
    std::vector<int64_t> stride(t.shape.size(), 1);
    for (size_t d = t.shape.size(); d-- > 1;) stride[d - 1] = stride[d] * t.shape[d];
    p.tuple(stride);
    p.op('\x89');
    p.global("collections", "OrderedDict");
    p.op(')');
    p.op('R');
    p.op('t');
    p.op('R');
  }
  p.op('u');
  p.op('s');
  p.op('.');
  write_atomically(path, "", [&](const std::string& tmp) {
    std::remove(tmp.c_str());
    int err = 0;
    zip_t* z = zip_open(tmp.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &err);
    if (!z) throw Error(path + ": cannot create the archive");
    const std::string prefix = std::filesystem::path(path).stem().string() + "/";
    auto add = [&](const std::string& name, const void* data, size_t n) {
      zip_source_t* src = zip_source_buffer(z, data, n, 0);
      if (!src || zip_file_add(z, name.c_str(), src, ZIP_FL_OVERWRITE) < 0) {
        if (src) zip_source_free(src);
        zip_discard(z);
        throw Error(path + ": cannot add " + name + " to the archive");
      }
      // torch stores entries uncompressed (its reader maps them); do the same.
      zip_set_file_compression(z, zip_name_locate(z, name.c_str(), 0), ZIP_CM_STORE, 0);
    };
    static const char version[] = "3\n";
    add(prefix + "data.pkl", p.out.data(), p.out.size());
    for (size_t i = 0; i < order.size(); ++i) {
      const HostTensor& t = tensors.at(order[i]);
      add(prefix + "data/" + std::to_string(i), t.data.data(), t.data.size() * sizeof(float));
    }
    add(prefix + "version", version, 2);
    if (zip_close(z) != 0) {
      zip_discard(z);
      throw Error(path + ": writing the archive failed");
    }
  });
}

LoraMergeReport merge_lora(TensorMap& tensors, double alpha) {
  LoraMergeReport rep;
  const std::string a_suffix = ".lora_A.default.weight";
  std::vector<std::string> modules;
  for (const auto& [k, v] : tensors)
    if (k.size() > a_suffix.size() &&
        k.compare(k.size() - a_suffix.size(), a_suffix.size(), a_suffix) == 0)
      modules.push_back(k.substr(0, k.size() - a_suffix.size()));
  for (const std::string& p : modules) {
    auto need = [&](const std::string& key) -> HostTensor& {
      auto it = tensors.find(key);
      if (it == tensors.end()) throw Error("LoRA module " + p + ": missing tensor " + key);
      if (it->second.data.empty()) throw Error("LoRA tensor " + key + " is not floating point");
      return it->second;
    };
    HostTensor& A = need(p + a_suffix);
    HostTensor& B = need(p + ".lora_B.default.weight");
    HostTensor& W = need(p + ".base_layer.weight");
    if (A.shape.size() < 2 || B.shape.size() < 2 || W.shape.size() < 2)
      throw Error("LoRA module " + p + ": tensors of rank < 2");
    const int64_t r = A.shape[0];
    const int64_t out = B.shape[0];
    const size_t in_flat = A.numel() / static_cast<size_t>(r);  // in (x kh x kw)
    if (B.numel() != static_cast<size_t>(out * r) || W.shape[0] != out ||
        W.numel() != static_cast<size_t>(out) * in_flat)
      throw Error("LoRA module " + p + ": shapes A" + A.shape_str() + ", B" + B.shape_str() +
                  ", W" + W.shape_str() + " do not compose");
    if (rep.rank == 0) rep.rank = static_cast<int>(r);
    const double scale = alpha / static_cast<double>(r);
    for (int64_t o = 0; o < out; ++o)
      for (size_t i = 0; i < in_flat; ++i) {
        double acc = 0;
        for (int64_t q = 0; q < r; ++q)
          acc += double(B.data[o * r + q]) * double(A.data[q * in_flat + i]);
        float& w = W.data[o * in_flat + i];
        w = static_cast<float>(double(w) + scale * acc);
      }
    HostTensor merged = std::move(W);
    tensors.erase(p + ".base_layer.weight");
    tensors.erase(p + a_suffix);
    tensors.erase(p + ".lora_B.default.weight");
    tensors[p + ".weight"] = std::move(merged);
    if (auto b = tensors.find(p + ".base_layer.bias"); b != tensors.end()) {
      HostTensor bias = std::move(b->second);
      tensors.erase(b);
      tensors[p + ".bias"] = std::move(bias);
    }
    ++rep.merged;
  }
  // Drop peft's wrapper prefix: encoder.encoder.base_model.model.X -> encoder.encoder.X
  const std::string wrap = ".base_model.model";
  TensorMap renamed;
  for (auto& [k, v] : tensors) {
    std::string name = k;
    if (auto pos = name.find(wrap + "."); pos != std::string::npos) name.erase(pos, wrap.size());
    renamed[name] = std::move(v);
  }
  tensors = std::move(renamed);
  return rep;
}

}  // namespace waft
