// Checkpoint loading: the official tiny-s .pth (ZIP + restricted unpickler), LoRA merge,
// safetensors round trips, and refusals of hostile or broken files.
#include <openssl/evp.h>
#include <unistd.h>
#include <zip.h>

#include <Eigen/Dense>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "host/error.hpp"
#include "host/weights.hpp"
#include "tests/harness.hpp"

using namespace waft;
namespace fs = std::filesystem;

namespace {

const std::string kTiny = std::string(WAFT_TEST_DATA) + "/official-tiny-s";

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

fs::path temp_path(const std::string& name) {
  return fs::temp_directory_path() / ("waft-test-" + std::to_string(::getpid()) + "-" + name);
}

// A .pth-like ZIP with the given data.pkl (and optional extra entries).
void write_zip(const fs::path& path, const std::string& pickle,
               const std::vector<std::pair<std::string, std::string>>& extra = {}) {
  fs::remove(path);
  int err = 0;
  zip_t* z = zip_open(path.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &err);
  REQUIRE(z != nullptr);
  std::vector<std::pair<std::string, std::string>> all = {{"archive/data.pkl", pickle}};
  all.insert(all.end(), extra.begin(), extra.end());
  std::vector<std::string> keep;  // libzip reads the buffers at zip_close
  keep.reserve(all.size());
  for (const auto& [name, data] : all) {
    keep.push_back(data);
    zip_source_t* src = zip_source_buffer(z, keep.back().data(), keep.back().size(), 0);
    REQUIRE(zip_file_add(z, name.c_str(), src, ZIP_FL_OVERWRITE) >= 0);
  }
  REQUIRE(zip_close(z) == 0);
}

// Pickle pieces: a BINUNICODE string, and torch's rebuild of a 1-D float tensor of n elements
// from storage `key`.
std::string pkl_str(const std::string& x) {
  std::string o = "X";
  for (int k = 0; k < 4; ++k) o += static_cast<char>((x.size() >> (8 * k)) & 0xff);
  return o + x;
}

std::string pkl_int(int v) {
  std::string o = "J";
  for (int k = 0; k < 4; ++k) o += static_cast<char>((v >> (8 * k)) & 0xff);
  return o;
}

std::string pkl_tensor(const std::string& key, int n) {
  std::string p = "ctorch._utils\n_rebuild_tensor_v2\n(";
  p += "(" + pkl_str("storage") + "ctorch\nFloatStorage\n" + pkl_str(key) + pkl_str("cpu") +
       pkl_int(n) + "tQ";
  p += pkl_int(0) + "(" + pkl_int(n) + "t(" + pkl_int(1) + "t" + '\x89';
  p += "ccollections\nOrderedDict\n)RtR";
  return p;
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST_CASE("weights: the official tiny-s checkpoint loads with every key, shape and value") {
  const LoadedWeights w = load_weights(kTiny + "/model.pth");
  CHECK(w.format == "pth");
  // keys.txt (written by the official tooling): name \t shape \t dtype, in state-dict order.
  std::istringstream keys(read_text(kTiny + "/keys.txt"));
  std::string line;
  size_t n = 0;
  while (std::getline(keys, line)) {
    if (line.empty()) continue;
    std::istringstream f(line);
    std::string name, shape, dtype;
    std::getline(f, name, '\t');
    std::getline(f, shape, '\t');
    std::getline(f, dtype, '\t');
    REQUIRE_MESSAGE(w.tensors.count(name), "missing " << name);
    CHECK_MESSAGE(w.tensors.at(name).shape_str() == shape, name);
    CHECK(dtype == "float32");
    CHECK(w.order.at(n) == name);
    ++n;
  }
  CHECK(n == w.tensors.size());
  // The state-dict digest recorded by the fixture generator: sha256 over, in order, each key,
  // str(tuple(shape)), str(dtype) and the raw little-endian float32 bytes.
  EVP_MD_CTX* ctx = EVP_MD_CTX_new();
  EVP_DigestInit_ex(ctx, EVP_sha256(), nullptr);
  for (const std::string& k : w.order) {
    const HostTensor& t = w.tensors.at(k);
    const std::string dt = "torch.float32";
    EVP_DigestUpdate(ctx, k.data(), k.size());
    const std::string s = t.shape_str();
    EVP_DigestUpdate(ctx, s.data(), s.size());
    EVP_DigestUpdate(ctx, dt.data(), dt.size());
    EVP_DigestUpdate(ctx, t.data.data(), t.data.size() * sizeof(float));
  }
  unsigned char md[32];
  unsigned int len = 0;
  EVP_DigestFinal_ex(ctx, md, &len);
  EVP_MD_CTX_free(ctx);
  char hex[65];
  for (int i = 0; i < 32; ++i) std::snprintf(hex + 2 * i, 3, "%02x", md[i]);
  const auto arch = nlohmann::json::parse(read_text(kTiny + "/arch.json"));
  CHECK(std::string(hex) ==
        arch["state_dict_sha256(keys+shapes+dtypes+raw bytes)"].get<std::string>());
}

TEST_CASE("weights: LoRA merge folds B@A into the base weights and renames like merge_and_unload") {
  LoadedWeights w = load_weights(kTiny + "/model.pth");
  const std::string p = "encoder.encoder.base_model.model.blocks.1.attn.qkv";
  const HostTensor A = w.tensors.at(p + ".lora_A.default.weight");
  const HostTensor B = w.tensors.at(p + ".lora_B.default.weight");
  const HostTensor W = w.tensors.at(p + ".base_layer.weight");
  const std::string c = "encoder.encoder.base_model.model.patch_embed.proj";
  const HostTensor cA = w.tensors.at(c + ".lora_A.default.weight");  // (4, 3, 14, 14)
  const HostTensor cB = w.tensors.at(c + ".lora_B.default.weight");  // (64, 4, 1, 1)
  const HostTensor cW = w.tensors.at(c + ".base_layer.weight");
  const LoraMergeReport rep = merge_lora(w.tensors, 8.0);  // tiny-s: alpha 8, r 4
  CHECK(rep.merged == 9);                                  // patch_embed + 4 x (qkv, proj)
  CHECK(rep.rank == 4);
  for (const auto& [k, v] : w.tensors) {
    CHECK(k.find("lora_") == std::string::npos);
    CHECK(k.find("base_layer") == std::string::npos);
    CHECK(k.find("base_model") == std::string::npos);
  }
  using Mat = Eigen::Matrix<float, -1, -1, Eigen::RowMajor>;
  auto map = [](const HostTensor& t, long rows) {
    return Eigen::Map<const Mat>(t.data.data(), rows, long(t.numel()) / rows).cast<double>();
  };
  const Eigen::MatrixXd want = map(W, 192) + 2.0 * map(B, 192) * map(A, 4);
  const HostTensor& got = w.tensors.at("encoder.encoder.blocks.1.attn.qkv.weight");
  CHECK((map(got, 192) - want).cwiseAbs().maxCoeff() < 1e-6);
  const Eigen::MatrixXd cwant = map(cW, 64) + 2.0 * map(cB, 64) * map(cA, 4);
  const HostTensor& cgot = w.tensors.at("encoder.encoder.patch_embed.proj.weight");
  CHECK(cgot.shape_str() == "(64, 3, 14, 14)");
  CHECK((map(cgot, 64) - cwant).cwiseAbs().maxCoeff() < 1e-6);
  CHECK(w.tensors.count("encoder.encoder.patch_embed.proj.bias"));
}

TEST_CASE("weights: safetensors round trip in float32 and float16, with metadata") {
  LoadedWeights w = load_weights(kTiny + "/model.pth");
  const fs::path f32 = temp_path("w32.safetensors"), f16 = temp_path("w16.safetensors");
  save_safetensors(f32, w.tensors, {{"config", "{\"max_disp\": 48}"}});
  save_safetensors(f16, w.tensors, {}, /*half=*/true);
  const LoadedWeights r32 = load_weights(f32);
  const LoadedWeights r16 = load_weights(f16);
  CHECK(r32.format == "safetensors");
  CHECK(r32.metadata.at("config") == "{\"max_disp\": 48}");
  REQUIRE(r32.tensors.size() == w.tensors.size());
  double max16 = 0;
  for (const auto& [k, t] : w.tensors) {
    CHECK(r32.tensors.at(k).shape == t.shape);
    CHECK(r32.tensors.at(k).data == t.data);
    const auto& h = r16.tensors.at(k);
    CHECK(h.dtype == "F16");
    for (size_t i = 0; i < t.data.size(); ++i)
      max16 = std::max(max16, std::fabs(double(h.data[i]) - t.data[i]) /
                                  std::max(1e-3, std::fabs(double(t.data[i]))));
  }
  CHECK(max16 < 1e-3);  // half precision: 11-bit significand, |x| >= 1e-3 keeps relative 2^-11
  fs::remove(f32);
  fs::remove(f16);
}

TEST_CASE("weights: half conversions round to nearest and keep specials") {
  CHECK(half_to_float(0x3c00) == 1.0f);
  CHECK(half_to_float(0xc000) == -2.0f);
  CHECK(half_to_float(0x0001) == std::ldexp(1.0f, -24));
  CHECK(std::isinf(half_to_float(0x7c00)));
  CHECK(std::isnan(half_to_float(0x7e00)));
  for (float f : {0.f, 1.f, -3.5f, 65504.f, 1e-5f, 0.1f, 1234.567f})
    CHECK(std::fabs(half_to_float(float_to_half(f)) - f) <= std::fabs(f) * 4.9e-4f + 6e-8f);
  CHECK(float_to_half(1e6f) == 0x7c00);
  CHECK(bfloat16_to_float(0x3f80) == 1.0f);
}

TEST_CASE("weights: a checkpoint under 'model' with optimizer state and counters loads") {
  // {'epoch': 5, 'optimizer': {'lr': 0.1, 'state': {'m': <tensor>}}, 'model': {'w': <tensor>}}
  std::string pkl = std::string("\x80\x02") + "(" + pkl_str("epoch") + pkl_int(5);
  std::string lr = "G";
  const double v = 0.1;
  uint64_t bits;
  std::memcpy(&bits, &v, 8);
  for (int k = 7; k >= 0; --k) lr += static_cast<char>((bits >> (8 * k)) & 0xff);
  pkl += pkl_str("optimizer") + "(" + pkl_str("lr") + lr + pkl_str("state") + "(" + pkl_str("m") +
         pkl_tensor("1", 2) + "d" + "d";
  pkl += pkl_str("model") + "(" + pkl_str("w") + pkl_tensor("0", 4) + "d" + "d.";
  const float w[4] = {1.5f, -2.f, 0.25f, 8.f};
  const float m[2] = {9.f, 9.f};
  const fs::path f = temp_path("with-optimizer.pth");
  write_zip(f, pkl,
            {{"archive/data/0", std::string(reinterpret_cast<const char*>(w), 16)},
             {"archive/data/1", std::string(reinterpret_cast<const char*>(m), 8)}});
  const LoadedWeights lw = load_weights(f);
  fs::remove(f);
  REQUIRE(lw.tensors.size() == 1);  // only the model's tensors
  CHECK(lw.tensors.at("w").data == std::vector<float>(w, w + 4));
}

TEST_CASE("weights: hostile and broken files are refused with the cause named") {
  // Pickles that would run code under torch.load.
  for (const char* g :
       {"os\nsystem\n", "builtins\neval\n", "subprocess\nPopen\n", "posix\nsystem\n"}) {
    const std::string pkl = std::string("\x80\x02") + "c" + g + "X\x02\x00\x00\x00ls\x85R.";
    const fs::path f = temp_path("evil.pth");
    write_zip(f, pkl);
    std::string mod(g);
    mod[mod.find('\n')] = '.';
    mod.pop_back();
    const std::string e = error_of([&] { load_weights(f); });
    CHECK_MESSAGE(e.find("refusing global '" + mod + "'") != std::string::npos, e);
    fs::remove(f);
  }
  // A ZIP cut in half.
  {
    const std::string full = read_text(kTiny + "/model.pth");
    const fs::path f = temp_path("cut.pth");
    std::ofstream(f, std::ios::binary) << full.substr(0, full.size() / 2);
    CHECK(error_of([&] { load_weights(f); }).find(f.string()) == 0);
    fs::remove(f);
  }
  // A tensor whose storage is shorter than it claims.
  {
    // {'w': _rebuild_tensor_v2(('storage', FloatStorage, '0', 'cpu', 1000), 0, (1000,), (1,),
    //                         False, OrderedDict())} with only 16 bytes of storage.
    const std::string pkl =
        std::string("\x80\x02") + "}" + pkl_str("w") + pkl_tensor("0", 1000) + "s.";
    const fs::path f = temp_path("short.pth");
    write_zip(f, pkl, {{"archive/data/0", std::string(16, '\0')}});
    const std::string e = error_of([&] { load_weights(f); });
    CHECK_MESSAGE(e.find("archive/data/0 holds 16 bytes") != std::string::npos, e);
    fs::remove(f);
  }
  // A safetensors header that lies about its length, and one whose offsets leave the file.
  {
    const fs::path f = temp_path("lie.safetensors");
    std::string big("\xff\xff\xff\xff\x00\x00\x00\x00{}", 10);
    std::ofstream(f, std::ios::binary) << big;
    CHECK(error_of([&] { load_weights(f); }).find("header claims") != std::string::npos);
    const std::string h = R"({"w":{"dtype":"F32","shape":[4],"data_offsets":[0,16]}})";
    std::string s(8, '\0');
    s[0] = static_cast<char>(h.size());
    std::ofstream(f, std::ios::binary | std::ios::trunc) << s << h << std::string(8, '\0');
    CHECK(error_of([&] { load_weights(f); }).find("outside") != std::string::npos);
    fs::remove(f);
  }
  // A stored entry changed after zipping: the CRC-32 check refuses it (libzip verifies it only
  // when a read reaches the end of the entry).
  {
    const fs::path f = temp_path("crc.pth");
    const std::string pkl =
        std::string("\x80\x02") + "}" + pkl_str("w") + pkl_tensor("0", 1000) + "s.";
    std::string data(4000, '\0');  // incompressible, so that it is stored as it is
    uint32_t x = 12345;
    for (char& c : data) c = static_cast<char>((x = x * 1664525u + 1013904223u) >> 24);
    write_zip(f, pkl, {{"archive/data/0", data}});
    std::string bytes = read_text(f.string());
    const auto at = bytes.find(data.substr(1000, 64));
    REQUIRE(at != std::string::npos);
    bytes[at + 10] = 'B';
    std::ofstream(f, std::ios::binary | std::ios::trunc) << bytes;
    const std::string e = error_of([&] { load_weights(f); });
    CHECK_MESSAGE(e.find("archive/data/0 is corrupt (CRC error)") != std::string::npos, e);
    fs::remove(f);
  }
  // A view whose stride wraps round 2^64 (5 elements, stride 2^62, on a 4-element storage).
  {
    std::string pkl = std::string("\x80\x02") + "}" + pkl_str("w") + pkl_tensor("0", 4) + "s.";
    const std::string size_stride = "(" + pkl_int(4) + "t(" + pkl_int(1) + "t";
    const std::string wrapped =
        "(" + pkl_int(5) + "t(" + std::string("\x8a\x08\x00\x00\x00\x00\x00\x00\x00\x40", 10) + "t";
    pkl.replace(pkl.find(size_stride), size_stride.size(), wrapped);
    const fs::path f = temp_path("stride.pth");
    write_zip(f, pkl, {{"archive/data/0", std::string(16, '\0')}});
    const std::string e = error_of([&] { load_weights(f); });
    CHECK_MESSAGE(e.find("offset and strides overflow") != std::string::npos, e);
    fs::remove(f);
  }
  CHECK(error_of([] { load_weights("/nonexistent/model.pth"); }).find("/nonexistent/model.pth") ==
        0);
}
