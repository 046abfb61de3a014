// The command-line program end to end: `run` on the fixture checkpoints reproduces the official
// disp_pred through the .pth with its YAML and through a converted .safetensors without one;
// bad input fails with a clear message, a non-zero exit and no output file.
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "host/image_io.hpp"
#include "host/npy.hpp"
#include "host/weights.hpp"
#include "tests/harness.hpp"

using namespace waft;
namespace fs = std::filesystem;

namespace {

struct Result {
  int rc;
  std::string output;
};

// env: assignments put before the command ("WAFT_WINOGRAD=0"), or "".
Result sh(const std::string& args, const std::string& env = "") {
  const fs::path log =
      fs::temp_directory_path() / ("waft-cli-" + std::to_string(::getpid()) + ".log");
  const std::string cmd =
      env + (env.empty() ? "" : " ") + WAFT_CLI + " " + args + " > " + log.string() + " 2>&1";
  const int status = std::system(cmd.c_str());
  std::ifstream in(log);
  std::stringstream s;
  s << in.rdbuf();
  fs::remove(log);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, s.str()};
}

fs::path scratch() {
  const fs::path d = fs::temp_directory_path() / ("waft-cli-test-" + std::to_string(::getpid()));
  fs::create_directories(d);
  return d;
}

// run + compare with disp_pred_f64 within 5x the official float32 distance (+1e-4 of range).
void check_run(const std::string& root, const std::string& weights, const std::string& extra,
               const fs::path& out_dir) {
  std::ifstream cj(root + "/checks.json");
  const auto checks = nlohmann::json::parse(cj);
  for (const auto& e : fs::directory_iterator(root)) {
    const std::string input = e.path().filename().string();
    if (!e.is_directory() || input.rfind("in_", 0) != 0) continue;
    const std::string dir = root + "/" + input;
    const fs::path out = out_dir / (input + ".pfm");
    const Result r = sh("run --weights " + weights + " --left " + dir + "/left.png --right " + dir +
                        "/right.png --out " + out.string() + " " + extra + " --quiet");
    REQUIRE_MESSAGE(r.rc == 0, r.output);
    int h = 0, w = 0;
    const std::vector<float> got = read_pfm(out.string(), h, w);
    const NpyArray ref = read_npy(dir + "/disp_pred_f64.npy");
    REQUIRE(ref.data.size() == got.size());
    double mx = 0, sum = 0, range = 0;
    for (size_t i = 0; i < got.size(); ++i) {
      const double err = std::fabs(double(got[i]) - ref.data[i]);
      mx = std::max(mx, err);
      sum += err;
      range = std::max(range, std::fabs(double(ref.data[i])));
    }
    const double f32 = checks["cases"][input]["f32_vs_f64_max_abs"]["disp_pred"].get<double>();
    const double tol = 5 * f32 + 1e-4 * range;
    MESSAGE(root.substr(root.rfind('/') + 1)
            << " " << input << " via " << fs::path(weights).extension().string()
            << ": disparity error max " << mx << " px, mean " << sum / got.size()
            << " px (official float32: " << f32 << "; tolerance " << tol << ")");
    if (const char* f = std::getenv("WAFT_ERROR_REPORT"); f && *f)
      std::ofstream(f, std::ios::app)
          << "cli " << input << " " << weights << "\t" << mx << "\t" << sum / got.size() << "\n";
    CHECK(mx <= tol);
  }
}

void check_fixture_cli(const std::string& root) {
  const fs::path d = scratch();
  check_run(root, root + "/model.pth", "--config " + root + "/config.yaml", d);
  const fs::path st = d / "model.safetensors";
  const Result c =
      sh("convert " + root + "/model.pth --config " + root + "/config.yaml -o " + st.string());
  REQUIRE_MESSAGE(c.rc == 0, c.output);
  check_run(root, st.string(), "", d);  // no YAML: the configuration comes from the metadata
  fs::remove_all(d);
}

}  // namespace

TEST_CASE("cli: run reproduces tiny-s disp_pred through .pth+YAML and converted .safetensors") {
  check_fixture_cli(std::string(WAFT_TEST_DATA) + "/official-tiny-s");
}

TEST_CASE("cli: run reproduces tiny-a disp_pred (../shared)") {
  const std::string root = std::string(WAFT_SHARED_DIR) + "/fixtures/official-tiny-a";
  if (!fs::exists(root + "/model.pth")) {
    MESSAGE("skipped: " << root << " is absent");
    return;
  }
  check_fixture_cli(root);
}

TEST_CASE("cli: --hierarchical with --tile matches the official result; --max-mem tiles") {
  const std::string T = std::string(WAFT_TEST_DATA) + "/official-tiny-s";
  const fs::path d = scratch();
  const std::string in = " --left " + T + "/in_64x96/left.png --right " + T + "/in_64x96/right.png";
  const Result r = sh("run --weights " + T + "/model.pth --config " + T + "/config.yaml" + in +
                      " --out " + (d / "h.pfm").string() + " --hierarchical 0.5,1 --tile 48x64");
  REQUIRE_MESSAGE(r.rc == 0, r.output);
  CHECK(r.output.find("levels: 0.5 (1 tile), 1 (4 tiles)") != std::string::npos);
  int h = 0, w = 0;
  const auto got = read_pfm((d / "h.pfm").string(), h, w);
  const NpyArray ref = read_npy(T + "/in_64x96/tiled_h0.5-1.0_t48x64_f64.npy");
  test::check_close(got, ref.data, 1e-3, 0, "cli --hierarchical 0.5,1 --tile 48x64");
  // A --max-mem below what the whole input needs but above the weights makes the CLI tile. The
  // tiny network at 64x96 needs some 7-8 MiB with its weights, and the threshold moves with the
  // packed weights' sizes (they follow the vector width, and Winograd's are 4-7x the direct
  // ones: the direct kernels are pinned here) and the activation plan, so the budget is found
  // by stepping down from 12 MiB in 0.5 MiB steps: every budget that runs whole must succeed,
  // and one must run in tiles before the weights alone no longer fit.
  bool tiled = false;
  std::string last;
  for (double mib = 12; mib >= 3 && !tiled; mib -= 0.5) {
    const Result m =
        sh("run --weights " + T + "/model.pth --config " + T + "/config.yaml" + in + " --out " +
               (d / "m.pfm").string() + " --max-mem " + std::to_string(mib),
           "WAFT_WINOGRAD=0");
    last = m.output;
    if (m.output.find("not even a 32x32 tile fits") != std::string::npos) break;
    REQUIRE_MESSAGE(m.rc == 0, m.output);
    tiled = m.output.find("tiles (--tile to choose)") != std::string::npos;
    if (tiled) MESSAGE("--max-mem " << mib << " tiles: " << m.output);
  }
  CHECK_MESSAGE(tiled, last);
  fs::remove_all(d);
}

TEST_CASE("cli: video writes one disparity per frame, warm starts after the first") {
  const std::string T = std::string(WAFT_TEST_DATA) + "/official-tiny-s";
  const fs::path d = scratch();
  fs::create_directories(d / "l");
  fs::create_directories(d / "r");
  for (int i = 0; i < 3; ++i) {
    char n[16];
    std::snprintf(n, sizeof n, "%06d.png", i);
    fs::copy_file(T + "/in_53x75/left.png", d / "l" / n);
    fs::copy_file(T + "/in_53x75/right.png", d / "r" / n);
  }
  const std::string args = "video --weights " + T + "/model.pth --config " + T +
                           "/config.yaml --left-seq " + (d / "l" / "%06d.png").string() +
                           " --right-seq " + (d / "r" / "%06d.png").string() + " --out-dir " +
                           (d / "out").string();
  const Result cold = sh(args);
  REQUIRE_MESSAGE(cold.rc == 0, cold.output);
  CHECK(cold.output.find("3 frames; per-frame latency: full") != std::string::npos);
  int h = 0, w = 0;
  const auto first = read_pfm((d / "out" / "disp_000000.pfm").string(), h, w);
  const auto third = read_pfm((d / "out" / "disp_000002.pfm").string(), h, w);
  CHECK(first == third);  // the same pair three times, no warm start: the same result
  const Result warm = sh(args + " --warm-start");
  REQUIRE_MESSAGE(warm.rc == 0, warm.output);
  CHECK(warm.output.find("frame 1:") != std::string::npos);
  CHECK(warm.output.find("(warm start)") != std::string::npos);
  CHECK(warm.output.find("warm start") != std::string::npos);
  CHECK(fs::exists(d / "out" / "disp_000002.pfm"));
  const Result bad =
      sh("video --weights " + T + "/model.pth --left-seq /nonexistent/%06d.png --right-seq " +
         (d / "r" / "%06d.png").string() + " --out-dir " + (d / "out2").string());
  CHECK(bad.rc != 0);
  CHECK_MESSAGE(bad.output.find("cannot open as an image sequence or video") != std::string::npos,
                bad.output);
  fs::remove_all(d);
}

TEST_CASE("cli: bad input gives a clear message, a non-zero exit and no output file") {
  const std::string T = std::string(WAFT_TEST_DATA) + "/official-tiny-s";
  const fs::path d = scratch();
  const std::string out = (d / "out.pfm").string();
  const std::string pair =
      " --left " + T + "/in_53x75/left.png --right " + T + "/in_53x75/right.png";
  struct Case {
    std::string args, expect;
  };
  const Case cases[] = {
      {"run --weights " + T + "/model.pth --left " + T + "/in_53x75/left.png --right " + T +
           "/in_64x96/right.png --out " + out,
       "differ in size"},
      {"run --weights " + T + "/model.pth --left /nonexistent.png --right " + T +
           "/in_53x75/right.png --out " + out,
       "/nonexistent.png: no such file"},
      {"run --weights " + T + "/model.pth --left " + T + "/config.yaml --right " + T +
           "/config.yaml --out " + out,
       "not an image"},
      {"run --weights " + T + "/config.yaml" + pair + " --out " + out,
       "neither a PyTorch checkpoint"},
      {"run --weights " + T + "/model.pth" + pair + " --out " + out + " --bogus",
       "unknown option '--bogus'"},
      {"run --weights " + T + "/model.pth" + pair + " --out " + out + " --iters -1",
       "--iters expects"},
      {"run --weights " + T + "/model.pth" + pair + " --out " + out + " --iters 0",
       "--iters expects an integer from 1"},
      {"run --weights " + T + "/model.pth --left " + (d / "empty.png").string() + " --right " + T +
           "/in_53x75/right.png --out " + out,
       "not an image (empty"},
      {"run --weights " + T + "/model.pth" + pair + " --out " + (d / "out.tiff").string(),
       "unsupported extension"},
      {"run --weights " + T + "/model.pth" + pair, "needs --out"},
      {"run --weights " + T + "/model.pth" + pair + " --out " + out + " --device no-such-device",
       "no OpenCL device matches"},
      {"run --weights " + T + "/model.pth" + pair + " --out " + out + " --tile 40x64",
       "--tile expects"},
      {"run --weights " + T + "/model.pth" + pair + " --out " + out + " --tile 0x64",
       "--tile expects"},
      {"run --weights " + T + "/model.pth" + pair + " --out " + out + " --scale 0",
       "--scale must be"},
      {"run --weights " + T + "/model.pth" + pair + " --out " + out + " --scale 1.5",
       "--scale must be"},
      {"run --weights " + T + "/model.pth" + pair + " --out " + out + " --hierarchical 1,0.5",
       "must increase"},
      {"run --weights " + T + "/model.pth" + pair + " --out " + out + " --max-mem 1",
       "not even a 32x32 tile fits"},
      {"run --weights " + T + "/model.pth" + pair + " --out " + out + " --budget-ms 0",
       "--budget-ms must be positive"},
      {"frobnicate", "unknown command"},
  };
  std::ofstream(d / "empty.png").close();
  for (const Case& c : cases) {
    const Result r = sh(c.args);
    CHECK_MESSAGE(r.rc != 0, c.args);
    CHECK_MESSAGE(r.output.find(c.expect) != std::string::npos, c.args << "\n" << r.output);
    CHECK_MESSAGE(!fs::exists(out), c.args);
  }
  // A checkpoint missing a tensor names it, and writes nothing.
  {
    const Result conv = sh("convert " + T + "/model.pth --config " + T + "/config.yaml -o " +
                           (d / "m.safetensors").string());
    REQUIRE(conv.rc == 0);
    LoadedWeights w = load_weights((d / "m.safetensors").string());
    w.tensors.erase("delta_disp_head.fc2.weight");
    save_safetensors((d / "broken.safetensors").string(), w.tensors, w.metadata);
    const Result r =
        sh("run --weights " + (d / "broken.safetensors").string() + pair + " --out " + out);
    CHECK(r.rc != 0);
    CHECK_MESSAGE(r.output.find("delta_disp_head.fc2.weight") != std::string::npos, r.output);
    CHECK(!fs::exists(out));
    // NaN in a weight, and a tensor of the wrong shape: refused, named.
    LoadedWeights nanw = load_weights((d / "m.safetensors").string());
    nanw.tensors.at("prop_bins_head.fc2.bias").data[3] = std::nanf("");
    save_safetensors((d / "nan.safetensors").string(), nanw.tensors, nanw.metadata);
    const Result rn =
        sh("run --weights " + (d / "nan.safetensors").string() + pair + " --out " + out);
    CHECK(rn.rc != 0);
    CHECK_MESSAGE(rn.output.find("'prop_bins_head.fc2.bias' holds NaN or Inf") != std::string::npos,
                  rn.output);
    LoadedWeights bad = load_weights((d / "m.safetensors").string());
    bad.tensors.at("delta_proj.fc2.weight").shape = {4, 16, 1, 1};
    save_safetensors((d / "shape.safetensors").string(), bad.tensors, bad.metadata);
    const Result rs =
        sh("run --weights " + (d / "shape.safetensors").string() + pair + " --out " + out);
    CHECK(rs.rc != 0);
    CHECK_MESSAGE(rs.output.find("delta_proj.fc2.weight") != std::string::npos, rs.output);
    CHECK(!fs::exists(out));
  }
  fs::remove_all(d);
}

TEST_CASE("cli: the --help of every subcommand lists every option it accepts") {
  const std::vector<std::string> model = {"--config", "--iters", "--max-disp", "--lora-alpha"};
  const std::vector<std::string> device = {"--device", "--max-mem", "--quiet", "WAFT_DEVICE"};
  const std::map<std::string, std::vector<std::string>> options = {
      {"run",
       {"--weights", "--left", "--right", "--out", "--vis", "--uncertainty", "--save-iters",
        "--calib", "--depth", "--cloud", "--z-far", "--repeat", "--tile", "--scale",
        "--hierarchical", "--budget-ms"}},
      {"eval",
       {"--dataset", "--root", "--split", "--weights", "--tile", "--max-pairs", "--json", "--csv",
        "middlebury", "eth3d", "kitti2012", "kitti2015"}},
      {"video",
       {"--left-seq", "--right-seq", "--out-dir", "--warm-start", "--format", "--max-frames"}},
      {"info", {}},
      {"convert", {"-o", "--half"}},
      {"devices", {}}};
  const Result overview = sh("--help");
  CHECK(overview.rc == 0);
  for (const auto& [cmd, flags] : options) {
    CHECK_MESSAGE(overview.output.find("waft-stereo " + cmd) != std::string::npos, cmd);
    const Result h = sh(cmd + " --help");
    CHECK(h.rc == 0);
    std::vector<std::string> all = flags;
    if (cmd != "devices") all.insert(all.end(), model.begin(), model.end());
    if (cmd == "run" || cmd == "eval" || cmd == "video")
      all.insert(all.end(), device.begin(), device.end());
    for (const auto& f : all) CHECK_MESSAGE(h.output.find(f) != std::string::npos, cmd << " " << f);
    // And an option the command does not take is refused by name.
    const Result bad = sh(cmd + " --no-such-flag");
    CHECK(bad.rc != 0);
    CHECK_MESSAGE(bad.output.find("--no-such-flag") != std::string::npos, bad.output);
  }
}

TEST_CASE("cli: gray, RGBA and 16-bit images are converted with a notice, to the same result") {
  const std::string T = std::string(WAFT_TEST_DATA) + "/official-tiny-s";
  const std::string in = T + "/in_53x75";
  const fs::path d = scratch();
  const cv::Mat l = cv::imread(in + "/left.png", cv::IMREAD_COLOR);
  const cv::Mat r = cv::imread(in + "/right.png", cv::IMREAD_COLOR);
  REQUIRE(!l.empty());
  cv::Mat rgba, l16;
  cv::cvtColor(l, rgba, cv::COLOR_BGR2BGRA);
  l.convertTo(l16, CV_16U, 257.0);  // v * 257 / 257 = v: the same image in 16 bits
  cv::imwrite((d / "rgba.png").string(), rgba);
  cv::imwrite((d / "l16.png").string(), l16);
  auto run = [&](const std::string& left, const std::string& name) {
    const Result res =
        sh("run --weights " + T + "/model.pth --config " + T + "/config.yaml" + " --left " + left +
           " --right " + in + "/right.png --out " + (d / (name + ".pfm")).string());
    REQUIRE_MESSAGE(res.rc == 0, res.output);
    int h = 0, w = 0;
    return std::make_pair(res.output, read_pfm((d / (name + ".pfm")).string(), h, w));
  };
  const auto base = run(in + "/left.png", "base");
  const auto a = run((d / "rgba.png").string(), "rgba");
  CHECK_MESSAGE(a.first.find("notice:") != std::string::npos, a.first);
  CHECK(a.second == base.second);  // the alpha channel is dropped, nothing else changes
  const auto b = run((d / "l16.png").string(), "l16");
  CHECK_MESSAGE(b.first.find("16-bit") != std::string::npos, b.first);
  CHECK(b.second == base.second);
  cv::Mat gray;
  cv::cvtColor(l, gray, cv::COLOR_BGR2GRAY);
  cv::imwrite((d / "gray.png").string(), gray);
  const auto g = run((d / "gray.png").string(), "gray");
  CHECK_MESSAGE(g.first.find("notice:") != std::string::npos, g.first);
  CHECK(g.second.size() == base.second.size());
  fs::remove_all(d);
}

TEST_CASE(
    "cli: --precision f16 runs tiny-s within the official half run's error; bad values fail") {
  // The bar of tests/test_model.cpp: twice the official forward's distance from float64 when it
  // stores every tensor in half (tests/data/official-tiny-s/lowp.json, bench/official_lowp.py).
  const std::string T = std::string(WAFT_TEST_DATA) + "/official-tiny-s";
  std::ifstream lj(T + "/lowp.json");
  const auto lowp = nlohmann::json::parse(lj);
  const fs::path d = scratch();
  const std::string input = "in_53x75", dir = T + "/" + input;
  const fs::path out = d / "f16.pfm";
  const Result r = sh("run --weights " + T + "/model.pth --config " + T + "/config.yaml --left " +
                      dir + "/left.png --right " + dir + "/right.png --out " + out.string() +
                      " --precision f16 --quiet");
  REQUIRE_MESSAGE(r.rc == 0, r.output);
  int h = 0, w = 0;
  const std::vector<float> got = read_pfm(out.string(), h, w);
  const NpyArray ref = read_npy(dir + "/disp_pred_f64.npy");
  REQUIRE(ref.data.size() == got.size());
  double mx = 0;
  for (size_t i = 0; i < got.size(); ++i)
    mx = std::max(mx, std::fabs(double(got[i]) - ref.data[i]));
  const double bar =
      lowp["cases"][input]["f16_half_emulated"]["disp_pred"]["max_abs"].get<double>();
  MESSAGE("cli --precision f16 " << input << ": max error " << mx << " px (official half run "
                                 << bar << ")");
  CHECK(mx <= test::kHalfMaxFactor * bar);  // the allowance of tests/harness.hpp
  CHECK(mx > 0);  // half storage does change the result: the flag reached the engine
  const Result bad = sh("run --weights " + T + "/model.pth --left " + dir + "/left.png --right " +
                        dir + "/right.png --out " + (d / "bad.pfm").string() + " --precision f8");
  CHECK(bad.rc != 0);
  CHECK_MESSAGE(bad.output.find("--precision f8: expected f32 or f16") != std::string::npos,
                bad.output);
  CHECK(!fs::exists(d / "bad.pfm"));
  fs::remove_all(d);
}
