// Disparity of a stereo pair through the C++ API: stereo_cpp MODEL CONFIG LEFT RIGHT OUT.pfm
// (CONFIG may be "" for a converted .safetensors).
#include <cstdio>
#include <waft/stereo.hpp>

int main(int argc, char** argv) {
  if (argc != 6) {
    std::fprintf(stderr, "usage: stereo_cpp MODEL CONFIG LEFT RIGHT OUT.pfm\n");
    return 2;
  }
  try {
    namespace ws = waft::stereo;
    ws::ModelOptions options;
    options.config = argv[2];
    const ws::Model model = ws::Model::load(argv[1], options);
    ws::Engine engine(model);
    const ws::Image left = ws::load_image(argv[3]), right = ws::load_image(argv[4]);
    const ws::Result r = engine.run(left, right);
    std::printf("waft-stereo %s on %s: %dx%d, %d iterations, %.1f ms\n", ws::version(),
                engine.device().name.c_str(), r.width, r.height, r.iterations_run, r.latency_ms);
    for (const auto& stage : r.stages)
      std::printf("  %-16s %8.1f ms\n", stage.name.c_str(), stage.ms);
    ws::write_disparity(argv[5], r.height, r.width, r.disparity);
  } catch (const waft::Error& e) {
    std::fprintf(stderr, "stereo_cpp: %s\n", e.what());
    return 1;
  }
  return 0;
}
