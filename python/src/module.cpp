// waft_stereo._waft_stereo: the public C++ API (waft/stereo.hpp) for Python, with numpy arrays in
// and out. The Python half (python/waft_stereo/__init__.py) adds keyword handling, docstrings and
// the result types; everything that touches a library object is here, so that a user cannot
// reach a library call with arguments it was not meant to get.
//
// Errors: the library throws waft::Error for every failure. Which Python exception it becomes is
// decided by where it came from (the argument checks each entry point makes, whether a file it
// was given exists) rather than by the library, whose exception carries no kind; the message is
// always the library's own.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/pair.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/unique_ptr.h>
#include <nanobind/stl/vector.h>

#include <atomic>
#include <cstring>
#include <filesystem>
#include <initializer_list>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "waft/stereo.hpp"

namespace nb = nanobind;
namespace ws = waft::stereo;

namespace {

// waft_stereo.Error (a RuntimeError): format and device errors, with the OpenCL status in
// .cl_code (0 when the error did not come from OpenCL).
PyObject* g_error = nullptr;

[[noreturn]] void raise(PyObject* type, const std::string& message, int cl_code = 0) {
  if (type == g_error) {
    nb::object exc = nb::steal(PyObject_CallFunction(type, "s", message.c_str()));
    if (!exc.is_valid()) throw nb::python_error();
    nb::setattr(exc, "cl_code", nb::int_(cl_code));
    PyErr_SetObject(type, exc.ptr());
  } else {
    PyErr_SetString(type, message.c_str());
  }
  throw nb::python_error();
}

// The Python exception of a library error thrown by an entry point: ValueError when the message
// is one of that entry point's argument checks (markers), FileNotFoundError when an input file
// it was given is absent, OSError when an output could not be written, waft_stereo.Error for the
// rest (malformed or refused files, devices). Called with the GIL held.
[[noreturn]] void translate(const waft::Error& e, std::initializer_list<const char*> markers,
                            std::initializer_list<const std::string*> inputs = {}) {
  const std::string m = e.what();
  if (e.cl_code() == 0)
    for (const char* k : markers)
      if (m.find(k) != std::string::npos) raise(PyExc_ValueError, m);
  for (const std::string* p : inputs) {
    std::error_code ec;
    if (!p->empty() && !std::filesystem::exists(*p, ec)) raise(PyExc_FileNotFoundError, m);
  }
  if (e.cl_code() == 0 &&
      (m.find("cannot write") != std::string::npos || m.find("write failed") != std::string::npos))
    raise(PyExc_OSError, m);
  raise(g_error, m, e.cl_code());
}

// Checks for arrays: the Python half passes C-contiguous arrays (np.ascontiguousarray), but the
// module does not rely on it for memory safety.
using Array = nb::ndarray<nb::ro, nb::c_contig, nb::device::cpu>;

bool is_u8(const Array& a) {
  return a.dtype() == nb::dtype<uint8_t>();
}
bool is_f32(const Array& a) {
  return a.dtype() == nb::dtype<float>();
}

std::string shape_of(const Array& a) {
  std::string s = "(";
  for (size_t i = 0; i < a.ndim(); ++i) s += (i ? ", " : "") + std::to_string(a.shape(i));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

std::string dtype_name(const Array& a) {
  const auto d = a.dtype();
  const char* kind = d.code == uint8_t(nb::dlpack::dtype_code::Int)     ? "int"
                     : d.code == uint8_t(nb::dlpack::dtype_code::UInt)  ? "uint"
                     : d.code == uint8_t(nb::dlpack::dtype_code::Float) ? "float"
                     : d.code == uint8_t(nb::dlpack::dtype_code::Bool)  ? "bool"
                                                                        : "other";
  return std::string(kind) + std::to_string(d.bits);
}

// H x W x 3 RGB, uint8 or float32 (0..255).
void check_image(const char* what, const Array& a) {
  if (a.ndim() != 3 || a.shape(2) != 3)
    raise(PyExc_ValueError,
          std::string(what) + ": expected an H x W x 3 RGB array, got shape " + shape_of(a));
  if (!is_u8(a) && !is_f32(a))
    raise(PyExc_ValueError,
          std::string(what) + ": expected dtype uint8 or float32, got " + dtype_name(a));
  if (a.shape(0) < 1 || a.shape(1) < 1 || a.shape(0) > 65536 || a.shape(1) > 65536)
    raise(PyExc_ValueError, std::string(what) + ": image size " + shape_of(a) + " out of range");
}

// H x W float32.
void check_map(const char* what, const Array& a) {
  if (a.ndim() != 2)
    raise(PyExc_ValueError,
          std::string(what) + ": expected an H x W array, got shape " + shape_of(a));
  if (!is_f32(a))
    raise(PyExc_ValueError, std::string(what) + ": expected dtype float32, got " + dtype_name(a));
}

// Without the GIL: the arrays are kept alive by the caller's references.
ws::Image to_image(const Array& a) {
  ws::Image im;
  im.height = int(a.shape(0));
  im.width = int(a.shape(1));
  const size_t n = a.size();
  im.rgb.resize(n);
  if (is_u8(a)) {
    const auto* p = static_cast<const uint8_t*>(a.data());
    for (size_t i = 0; i < n; ++i) im.rgb[i] = float(p[i]);
  } else {
    std::memcpy(im.rgb.data(), a.data(), n * sizeof(float));
  }
  return im;
}

std::vector<float> to_vector(const Array& a) {
  const auto* p = static_cast<const float*>(a.data());
  return std::vector<float>(p, p + a.size());
}

// A numpy array that owns the vector's buffer (moved, not copied): the capsule frees it when the
// array goes away.
nb::object to_numpy(std::vector<float>&& v, std::initializer_list<size_t> shape) {
  auto owned = std::make_unique<std::vector<float>>(std::move(v));
  float* data = owned->data();
  nb::capsule owner(owned.get(),
                    [](void* p) noexcept { delete static_cast<std::vector<float>*>(p); });
  owned.release();  // the capsule owns it now
  return nb::cast(nb::ndarray<nb::numpy, float>(data, shape, owner));
}

nb::dict describe_device(const ws::DeviceDescription& d) {
  nb::dict o;
  o["index"] = d.index;
  o["platform"] = d.platform;
  o["platform_version"] = d.platform_version;
  o["name"] = d.name;
  o["vendor"] = d.vendor;
  o["type"] = d.type;
  o["version"] = d.version;
  o["driver_version"] = d.driver_version;
  o["opencl_c_version"] = d.opencl_c_version;
  o["compute_units"] = d.compute_units;
  o["global_mem_bytes"] = d.global_mem_bytes;
  o["max_alloc_bytes"] = d.max_alloc_bytes;
  o["local_mem_bytes"] = d.local_mem_bytes;
  o["local_mem_dedicated"] = d.local_mem_dedicated;
  o["max_work_group_size"] = d.max_work_group_size;
  o["fp16"] = d.fp16;
  o["subgroups"] = d.subgroups;
  o["kernel_styles"] = d.kernel_styles;
  o["worker_threads"] = d.worker_threads;
  return o;
}

// ---- Model ---------------------------------------------------------------------------------

struct Model {
  ws::Model model;
};

Model load_model(const std::string& path, const std::optional<std::string>& config,
                 std::optional<int> iters, std::optional<double> max_disp,
                 std::optional<double> lora_alpha) {
  ws::ModelOptions o;
  o.config = config.value_or("");
  o.iterations = iters;
  o.max_disp = max_disp;
  o.lora_alpha = lora_alpha;
  try {
    nb::gil_scoped_release unlocked;  // a large checkpoint takes seconds to read and merge
    return Model{ws::Model::load(path, o)};
  } catch (const waft::Error& e) {
    translate(e, {"iterations must be", "max_disp must be", "lora_alpha must be"},
              {&path, &o.config});
  }
}

// ---- Engine --------------------------------------------------------------------------------

// An engine runs one input at a time (its graphs and buffers are reused): a second caller, from
// another thread or from inside an on_iteration callback, is refused instead of waiting, so that
// misuse shows at once rather than as a serialised or deadlocked program.
struct Engine {
  explicit Engine(ws::Engine&& e) : engine(std::move(e)) {}
  ws::Engine engine;
  std::atomic<bool> busy{false};

  struct Claim {
    explicit Claim(Engine& e) : e_(e) {
      bool expected = false;
      if (!e.busy.compare_exchange_strong(expected, true))
        raise(PyExc_RuntimeError,
              "this Engine is already running (in another thread, or the on_iteration callback "
              "called it): an Engine runs one input at a time; use one Engine per thread");
    }
    ~Claim() { e_.busy.store(false); }
    Claim(const Claim&) = delete;
    Claim& operator=(const Claim&) = delete;

   private:
    Engine& e_;
  };
};

std::unique_ptr<Engine> make_engine(const Model& model, const std::string& device, int tile_height,
                                    int tile_width, const std::vector<double>& scales,
                                    double max_mem_mib, bool profile,
                                    const std::string& precision) {
  ws::EngineOptions o;
  o.device = device;
  o.tile_height = tile_height;
  o.tile_width = tile_width;
  o.scales = scales;
  o.max_device_mib = max_mem_mib;
  o.profile = profile;
  try {
    o.precision = ws::parse_precision(precision);
  } catch (const waft::Error& e) {
    raise(PyExc_ValueError, e.what());
  }
  try {
    nb::gil_scoped_release unlocked;  // opening the device and uploading weights
    return std::make_unique<Engine>(ws::Engine(model.model, o));
  } catch (const waft::Error& e) {
    translate(e, {"tile size must", "tiles must be", "scales must", "max_device_mib must"});
  }
}

nb::dict plan_dict(const ws::Plan& p) {
  nb::dict o;
  o["tiled"] = p.tiled;
  o["tile_height"] = p.tile_height;
  o["tile_width"] = p.tile_width;
  o["tiles_per_level"] = p.tiles_per_level;
  o["kernels"] = p.kernels;
  o["peak_device_bytes"] = p.peak_device_bytes;
  o["sum_device_bytes"] = p.sum_device_bytes;
  o["build_ms"] = p.build_ms;
  return o;
}

const char* const kRunMarkers[] = {"differ in size", "input size", "run: ", "warm starts work"};

nb::dict prepare(Engine& self, int height, int width, bool warm_start) {
  Engine::Claim claim(self);
  ws::Plan p;
  try {
    nb::gil_scoped_release unlocked;
    p = self.engine.prepare(height, width, warm_start);
  } catch (const waft::Error& e) {
    translate(e, {kRunMarkers[1], kRunMarkers[3]});
  }
  return plan_dict(p);
}

// stop_after: stop after this many iterations (0: as configured). The callback runs on the
// calling thread with the GIL taken back; an exception it raises stops the run and is raised by
// run() once the engine is done (nothing Python-side crosses the library).
nb::dict run(Engine& self, const Array& left, const Array& right, std::optional<Array> disp_init,
             double budget_ms, nb::object on_iteration, int stop_after, bool keep_iterations) {
  check_image("left", left);
  check_image("right", right);
  if (disp_init) {
    check_map("disp_init", *disp_init);
    if (disp_init->shape(0) != left.shape(0) || disp_init->shape(1) != left.shape(1))
      raise(PyExc_ValueError, "disp_init: shape " + shape_of(*disp_init) +
                                  " is not the image size (" + std::to_string(left.shape(0)) +
                                  ", " + std::to_string(left.shape(1)) + ")");
  }
  if (!on_iteration.is_none() && !PyCallable_Check(on_iteration.ptr()))
    raise(PyExc_TypeError, "on_iteration must be callable (k, disparity) -> bool or None");
  if (stop_after < 0) raise(PyExc_ValueError, "iters must be positive");
  Engine::Claim claim(self);

  ws::RunOptions o;
  o.budget_ms = budget_ms;
  std::unique_ptr<nb::python_error> raised;  // from the callback
  if (!on_iteration.is_none() || stop_after > 0) {
    o.on_iteration = [&](int k, const std::vector<float>& d) -> bool {
      nb::gil_scoped_acquire locked;
      if (!on_iteration.is_none()) {
        try {
          std::vector<float> copy = d;
          nb::object r = on_iteration(k, to_numpy(std::move(copy), {left.shape(0), left.shape(1)}));
          if (!r.is_none()) {
            const int keep_going = PyObject_IsTrue(r.ptr());
            if (keep_going < 0) throw nb::python_error();
            if (!keep_going) return false;
          }
        } catch (nb::python_error& e) {
          raised = std::make_unique<nb::python_error>(std::move(e));
          return false;
        }
      }
      return stop_after == 0 || k + 1 < stop_after;
    };
  }

  ws::Result r;
  try {
    nb::gil_scoped_release unlocked;
    const ws::Image l = to_image(left), rt = to_image(right);
    std::vector<float> init;
    if (disp_init) {
      init = to_vector(*disp_init);
      o.disparity_init = &init;
    }
    r = self.engine.run(l, rt, o);
  } catch (const waft::Error& e) {
    if (raised) throw *raised;
    translate(e, {kRunMarkers[0], kRunMarkers[1], kRunMarkers[2], kRunMarkers[3]});
  }
  if (raised) throw *raised;

  const size_t h = size_t(r.height), w = size_t(r.width);
  nb::dict out;
  out["disparity"] = to_numpy(std::move(r.disparity), {h, w});
  out["uncertainty"] =
      r.uncertainty.empty() ? nb::none() : to_numpy(std::move(r.uncertainty), {h, w});
  nb::list iterations;
  if (keep_iterations)
    for (auto& it : r.iterations) iterations.append(to_numpy(std::move(it), {h, w}));
  out["iterations"] = iterations;
  out["iterations_run"] = r.iterations_run;
  nb::dict stages;
  for (const auto& s : r.stages) stages[nb::str(s.name.c_str())] = s.ms;
  out["stage_ms"] = stages;
  out["latency_ms"] = r.latency_ms;
  out["notices"] = r.notices;
  return out;
}

// ---- files, depth, point clouds --------------------------------------------------------------

nb::object read_image(const std::string& path) {
  ws::Image im;
  try {
    nb::gil_scoped_release unlocked;
    im = ws::load_image(path);
  } catch (const waft::Error& e) {
    translate(e, {}, {&path});
  }
  const size_t h = size_t(im.height), w = size_t(im.width);
  return nb::make_tuple(to_numpy(std::move(im.rgb), {h, w, 3}), im.notices);
}

nb::object read_disparity(const std::string& path) {
  try {
    int h = 0, w = 0;
    std::vector<float> d;
    {
      nb::gil_scoped_release unlocked;
      d = ws::read_disparity(path, h, w);
    }
    return to_numpy(std::move(d), {size_t(h), size_t(w)});
  } catch (const waft::Error& e) {
    translate(e, {"unsupported extension"}, {&path});
  }
}

void write_disparity(const std::string& path, const Array& values) {
  check_map("disparity", values);
  try {
    nb::gil_scoped_release unlocked;
    ws::write_disparity(path, int(values.shape(0)), int(values.shape(1)), to_vector(values));
  } catch (const waft::Error& e) {
    translate(e, {"unsupported extension", "unknown output format"});
  }
}

std::pair<float, float> write_colormap(const std::string& path, const Array& values, float lo,
                                       float hi) {
  check_map("values", values);
  try {
    nb::gil_scoped_release unlocked;
    return ws::write_colormap(path, int(values.shape(0)), int(values.shape(1)), to_vector(values),
                              lo, hi);
  } catch (const waft::Error& e) {
    translate(e, {"with extension", "unknown output format"});
  }
}

ws::Calibration calibration(const std::vector<double>& K, double baseline) {
  if (K.size() != 9) raise(PyExc_ValueError, "K: expected 9 values (3 x 3, row-major)");
  ws::Calibration c;
  for (int i = 0; i < 9; ++i) c.K[i] = K[size_t(i)];
  c.baseline = baseline;
  return c;
}

nb::object read_calibration(const std::string& path) {
  try {
    const ws::Calibration c = ws::read_calibration(path);
    return nb::make_tuple(std::vector<double>(c.K, c.K + 9), c.baseline);
  } catch (const waft::Error& e) {
    translate(e, {}, {&path});
  }
}

nb::object disparity_to_depth(const Array& disparity, const std::vector<double>& K,
                              double baseline) {
  check_map("disparity", disparity);
  const ws::Calibration c = calibration(K, baseline);
  const size_t h = disparity.shape(0), w = disparity.shape(1);
  try {
    std::vector<float> d;
    {
      nb::gil_scoped_release unlocked;
      d = ws::disparity_to_depth(int(h), int(w), to_vector(disparity), c);
    }
    return to_numpy(std::move(d), {h, w});
  } catch (const waft::Error& e) {
    translate(e, {"disparity_to_depth"});
  }
}

size_t write_point_cloud(const std::string& path, const Array& depth, const Array& rgb,
                         const std::vector<double>& K, double baseline, double z_far) {
  check_map("depth", depth);
  check_image("rgb", rgb);
  if (rgb.shape(0) != depth.shape(0) || rgb.shape(1) != depth.shape(1))
    raise(PyExc_ValueError,
          "rgb: shape " + shape_of(rgb) + " does not match depth " + shape_of(depth));
  const ws::Calibration c = calibration(K, baseline);
  try {
    nb::gil_scoped_release unlocked;
    const ws::Image colours = to_image(rgb);
    return ws::write_point_cloud(path, int(depth.shape(0)), int(depth.shape(1)), to_vector(depth),
                                 colours.rgb, c, z_far);
  } catch (const waft::Error& e) {
    translate(e, {"z_far must be", "do not make"});
  }
}

}  // namespace

NB_MODULE(_waft_stereo, m) {
  m.doc() = "Native half of waft_stereo (use the waft_stereo package, not this module).";
  static nb::object error = nb::steal(
      PyErr_NewExceptionWithDoc("waft_stereo.Error",
                                "A format or device error of the engine (a malformed or refused "
                                "file, an OpenCL failure); .cl_code is the OpenCL status or 0.",
                                PyExc_RuntimeError, nullptr));
  g_error = error.ptr();
  m.attr("Error") = error;

  m.def("version", [] { return std::string(ws::version()); });
  m.def("devices", [] {
    std::vector<ws::DeviceDescription> all;
    {
      nb::gil_scoped_release unlocked;
      all = ws::devices();
    }
    nb::list out;
    for (const auto& d : all) out.append(describe_device(d));
    return out;
  });

  nb::class_<Model>(m, "Model")
      .def_static("load", &load_model, nb::arg("path"), nb::arg("config").none(),
                  nb::arg("iters").none(), nb::arg("max_disp").none(), nb::arg("lora_alpha").none())
      .def_prop_ro("name", [](const Model& s) { return s.model.name(); })
      .def_prop_ro("iterations", [](const Model& s) { return s.model.iterations(); })
      .def_prop_ro("max_disp", [](const Model& s) { return s.model.max_disp(); })
      .def_prop_ro("parameters", [](const Model& s) { return s.model.parameters(); })
      .def_prop_ro("format", [](const Model& s) { return s.model.format(); })
      .def_prop_ro("tensors", [](const Model& s) { return s.model.tensors(); })
      .def_prop_ro("lora_modules_merged",
                   [](const Model& s) { return s.model.lora_modules_merged(); })
      .def_prop_ro("lora_rank", [](const Model& s) { return s.model.lora_rank(); })
      .def_prop_ro("lora_alpha", [](const Model& s) { return s.model.lora_alpha(); })
      .def_prop_ro("notices", [](const Model& s) { return s.model.notices(); })
      .def_prop_ro("warnings", [](const Model& s) { return s.model.warnings(); })
      .def("describe", [](const Model& s) { return s.model.describe(); })
      .def(
          "save_safetensors",
          [](const Model& s, const std::string& path, bool half) {
            try {
              nb::gil_scoped_release unlocked;
              s.model.save_safetensors(path, half);
            } catch (const waft::Error& e) {
              translate(e, {});
            }
          },
          nb::arg("path"), nb::arg("half") = false);

  nb::class_<Engine>(m, "Engine")
      .def_static("create", &make_engine, nb::arg("model"), nb::arg("device"),
                  nb::arg("tile_height"), nb::arg("tile_width"), nb::arg("scales"),
                  nb::arg("max_mem_mib"), nb::arg("profile"), nb::arg("precision"))
      .def_prop_ro("device", [](const Engine& s) { return describe_device(s.engine.device()); })
      .def("prepare", &prepare, nb::arg("height"), nb::arg("width"), nb::arg("warm_start"))
      .def("run", &run, nb::arg("left"), nb::arg("right"), nb::arg("disp_init").none(),
           nb::arg("budget_ms"), nb::arg("on_iteration").none(), nb::arg("stop_after"),
           nb::arg("keep_iterations"));

  m.def("read_image", &read_image, nb::arg("path"));
  m.def("read_disparity", &read_disparity, nb::arg("path"));
  m.def("write_disparity", &write_disparity, nb::arg("path"), nb::arg("values"));
  m.def("write_colormap", &write_colormap, nb::arg("path"), nb::arg("values"), nb::arg("lo"),
        nb::arg("hi"));
  m.def("read_calibration", &read_calibration, nb::arg("path"));
  m.def("disparity_to_depth", &disparity_to_depth, nb::arg("disparity"), nb::arg("K"),
        nb::arg("baseline"));
  m.def("write_point_cloud", &write_point_cloud, nb::arg("path"), nb::arg("depth"), nb::arg("rgb"),
        nb::arg("K"), nb::arg("baseline"), nb::arg("z_far"));
}
