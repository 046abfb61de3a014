// waft-make-checkpoint: writes a full-size official architecture with seeded random weights in
// the authors' on-disk format (PyTorch zip .pth, peft LoRA keys unmerged) and its YAML, for
// testing the loader, `info` and `run` at real sizes without downloading a checkpoint.
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <string>

#include "host/error.hpp"
#include "host/weights.hpp"
#include "model/arch.hpp"

using namespace waft;

int main(int argc, char** argv) {
  try {
    std::string arch, out, yaml;
    int seed = 1, rank = 8;
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      auto value = [&]() -> std::string {
        if (i + 1 >= argc) throw Error(a + " needs a value");
        return argv[++i];
      };
      if (a == "--help" || a == "-h") {
        std::puts(
            "usage: waft-make-checkpoint --arch dav2s-4|dav2b-4|dav2l-5 -o MODEL.pth [--yaml "
            "CFG.yaml]\n"
            "                            [--seed N] [--rank R]\n"
            "writes seeded random weights of an official architecture as a PyTorch .pth with peft\n"
            "LoRA keys (rank R, default 8), and with --yaml the matching official config");
        return 0;
      } else if (a == "--arch")
        arch = value();
      else if (a == "-o")
        out = value();
      else if (a == "--yaml")
        yaml = value();
      else if (a == "--seed")
        seed = std::atoi(value().c_str());
      else if (a == "--rank")
        rank = std::atoi(value().c_str());
      else
        throw Error("unknown option '" + a + "'");
    }
    if (arch.empty() || out.empty()) throw Error("--arch and -o are required (see --help)");
    if (rank < 1) throw Error("--rank must be positive");
    const ArchSpec spec = official_arch(arch);
    std::vector<std::string> order;
    std::fprintf(stderr, "generating %s (seed %d, LoRA rank %d)\n", spec.name.c_str(), seed, rank);
    const TensorMap t = official_checkpoint(spec, static_cast<uint32_t>(seed), rank, &order);
    std::fprintf(stderr, "writing %s (%zu tensors)\n", out.c_str(), t.size());
    save_pth(out, t, order);
    if (!yaml.empty()) {
      std::ofstream y(yaml);
      y << "ALGORITHM: \"waft\"\nWAFT:\n  MAX_DISP: " << spec.max_disp << "\n  LOSS: ['mixlap_"
        << spec.bins - 1 << "']\n  FEATURE_ENCODER:\n    TYPE: \"dav2\"\n    ARCH: \""
        << (spec.enc_dim == 384   ? "vits"
            : spec.enc_dim == 768 ? "vitb"
                                  : "vitl")
        << "\"\n    LORA_RANK: " << rank << "\n    LORA_ALPHA: " << 2 * rank
        << "\n  ITERATIVE_MODULE:\n    TASK: [";
      for (int i = 0; i < spec.iters; ++i) y << (i ? ", " : "") << "'delta'";
      y << "]\n    DELTA_ITER:\n      TYPE: \"vit\"\n      ARCH: \"vits\"\n      PATCH_SIZE: "
        << spec.iter_patch
        << "\n    PROP_ITER:\n      TYPE: \"vit\"\n      ARCH: \"vits\"\n      PATCH_SIZE: "
        << spec.iter_patch << "\n";
      if (!y) throw Error(yaml + ": cannot write");
    }
  } catch (const std::exception& e) {
    std::cerr << "waft-make-checkpoint: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
