// kernels/eltwise.cl against plain loops.
#include <cmath>
#include <iterator>

#include "host/ops/eltwise.hpp"
#include "tests/harness.hpp"

using namespace waft;

TEST_CASE("eltwise: unary GELU/SiLU/affine and add, both variants") {
  // 1, 210 and 26,928 values: the CPU variant's 16-value vectors with and without a tail.
  for (KernelStyle st : {KernelStyle::CPU, KernelStyle::Tiled})
    for (Shape s : {Shape{1, 1, 1, 1}, Shape{2, 7, 5, 3}, Shape{1, 33, 17, 48}}) {
      Graph g(test::device(), test::graph_options());
      Tuning tu = g.tuning();
      tu.conv = st;
      g.set_tuning(tu);
      const TensorId x = g.input("x", s), b = g.input("b", s);
      const TensorId ge = ops::gelu(g, "gelu", x), si = ops::silu(g, "silu", x);
      const TensorId af = ops::unary(g, "affine", x, ops::Act::None, 0.25f, -1.5f);
      const TensorId ad = ops::add(g, "add", x, b);
      for (TensorId t : {ge, si, af, ad}) g.mark_output(t);
      auto xv = test::random_vector(s.numel(), 1, -6.f, 6.f);
      // The ends of the kernels' exp (kernels/common.cl): exp(-x) underflows to 0 below -87.34
      // and saturates above 88, where SiLU must still give x and ~0 (the first shapes hold 1
      // and 525 values).
      const float ends[] = {-100.f, -88.5f, -87.5f, -30.f, 0.f, 30.f, 87.5f, 88.5f, 100.f};
      for (size_t i = 0; i < std::size(ends) && i < xv.size(); ++i)
        xv[xv.size() - 1 - i] = ends[i];  // exact in half too
      const auto bv = test::random_vector(s.numel(), 2);
      test::run_graph(g, {{x, xv}, {b, bv}});
      std::vector<float> rg(xv.size()), rs(xv.size()), ra(xv.size()), rd(xv.size());
      for (size_t i = 0; i < xv.size(); ++i) {
        const double v = xv[i];
        rg[i] = float(0.5 * v * (1 + std::erf(v / std::sqrt(2.0))));
        rs[i] = float(v / (1 + std::exp(-v)));
        ra[i] = float(v * 0.25 - 1.5);
        rd[i] = float(v + bv[i]);
      }
      const std::string tag = std::string(" ") + style_name(st) + " " + s.str();
      // GELU's float32 error is absolute, up to 8.4e-7 near |x| = 5 (kernels/common.cl), and
      // OpenCL lets a division be off by 2.5 ulp where it adds up to 5e-7 more.
      test::check_close(g.read(ge), rg, 1.5e-6, 1e-5, "gelu" + tag);
      // SiLU relative to its value, so that the negative tail (values down to 1e-36) is held
      // too: its 2^x form is within 1.02e-6 relative for |x| <= 20 and 1.3e-6 at x = -30
      // (kernels/common.cl, tools/check_silu_exp2.py), plus 2.5 ulp for OpenCL's division.
      test::check_close(g.read(si), rs, 1e-12, 5e-6, "silu" + tag);
      test::check_close(g.read(af), ra, 1e-6, 1e-6, "affine" + tag);
      test::check_close(g.read(ad), rd, 0, 0, "add" + tag);
    }
}
