// The public C API (include/waft/stereo.h) over the C++ one. Every entry point catches every
// exception: the message goes to a per-thread buffer, the kind of failure to a status code.
#include <cstring>
#include <memory>
#include <new>
#include <string>

#include "waft/stereo.h"
#include "waft/stereo.hpp"

using namespace waft::stereo;

struct waft_model {
  Model model;
};
struct waft_engine {
  Engine engine;
  std::string device_name;
};
struct waft_image {
  Image image;
};
struct waft_result {
  Result result;
};

namespace {

thread_local std::string last_error;

// The status of a failure, from its message: the engine's messages name their cause in words
// ("no such file", "CL_OUT_OF_RESOURCES"), which is what a C caller can act on.
waft_status classify(const std::string& m, int cl_code) {
  auto has = [&](const char* s) { return m.find(s) != std::string::npos; };
  if (has("CL_OUT_OF_") || has("CL_MEM_OBJECT_ALLOCATION_FAILURE") || has("out of memory"))
    return WAFT_ERROR_OUT_OF_MEMORY;
  if (cl_code != 0 || has("device") || has("OpenCL") || has("build log")) return WAFT_ERROR_DEVICE;
  if (has("no such file") || has("cannot open") || has("cannot write") || has("cannot read"))
    return WAFT_ERROR_IO;
  return WAFT_ERROR_FORMAT;
}

template <class F>
waft_status guard(F&& f) {
  try {
    f();
    last_error.clear();
    return WAFT_OK;
  } catch (const waft::Error& e) {
    last_error = e.what();
    return classify(last_error, e.cl_code());
  } catch (const std::bad_alloc&) {
    last_error = "out of host memory";
    return WAFT_ERROR_OUT_OF_MEMORY;
  } catch (const std::exception& e) {
    last_error = e.what();
    return WAFT_ERROR_INTERNAL;
  } catch (...) {
    last_error = "unknown error";
    return WAFT_ERROR_INTERNAL;
  }
}

// A handle the C caller owns until its *_free (which deletes it).
template <class T>
T* owned(T&& value) {
  return std::make_unique<T>(std::move(value)).release();
}

waft_status invalid(const char* what) {
  last_error = what;
  return WAFT_ERROR_INVALID_ARGUMENT;
}

}  // namespace

extern "C" {

const char* waft_version(void) {
  return version();
}

const char* waft_status_string(waft_status s) {
  switch (s) {
    case WAFT_OK:
      return "WAFT_OK";
    case WAFT_ERROR_INVALID_ARGUMENT:
      return "WAFT_ERROR_INVALID_ARGUMENT";
    case WAFT_ERROR_IO:
      return "WAFT_ERROR_IO";
    case WAFT_ERROR_FORMAT:
      return "WAFT_ERROR_FORMAT";
    case WAFT_ERROR_DEVICE:
      return "WAFT_ERROR_DEVICE";
    case WAFT_ERROR_OUT_OF_MEMORY:
      return "WAFT_ERROR_OUT_OF_MEMORY";
    case WAFT_ERROR_INTERNAL:
      return "WAFT_ERROR_INTERNAL";
  }
  return "WAFT_UNKNOWN_STATUS";
}

const char* waft_last_error(void) {
  return last_error.c_str();
}

int waft_device_count(void) {
  int n = 0;
  guard([&] { n = int(devices().size()); });
  return n;
}

const char* waft_device_name(int index) {
  thread_local std::string name;
  name.clear();
  guard([&] {
    const auto all = devices();
    if (index >= 0 && size_t(index) < all.size())
      name = all[size_t(index)].platform + " / " + all[size_t(index)].name;
  });
  return name.c_str();
}

waft_status waft_model_load_ex(const char* path, const char* config, int iterations,
                               double max_disp, waft_model** model) {
  if (!path || !model) return invalid("waft_model_load: path and model must not be NULL");
  *model = nullptr;
  return guard([&] {
    ModelOptions o;
    if (config) o.config = config;
    if (iterations >= 0) o.iterations = iterations;
    if (max_disp > 0) o.max_disp = max_disp;
    *model = owned(waft_model{Model::load(path, o)});
  });
}

waft_status waft_model_load(const char* path, const char* config, waft_model** model) {
  return waft_model_load_ex(path, config, -1, 0, model);
}

void waft_model_free(waft_model* model) {
  delete model;
}

int waft_model_iterations(const waft_model* model) {
  return model ? model->model.iterations() : -1;
}

waft_engine_options waft_engine_options_default(void) {
  waft_engine_options o;
  o.device = nullptr;
  o.tile_height = o.tile_width = 0;
  o.max_device_mib = 0;
  o.profile = 1;
  o.precision = WAFT_PRECISION_F32;
  return o;
}

waft_status waft_engine_create(const waft_model* model, const char* device, waft_engine** engine) {
  waft_engine_options o = waft_engine_options_default();
  o.device = device;
  return waft_engine_create_ex(model, &o, engine);
}

waft_status waft_engine_create_ex(const waft_model* model, const waft_engine_options* options,
                                  waft_engine** engine) {
  if (!model || !options || !engine)
    return invalid("waft_engine_create: model, options and engine must not be NULL");
  *engine = nullptr;
  const int th = options->tile_height, tw = options->tile_width;
  if ((th || tw) && (th <= 16 || tw <= 16 || th % 16 || tw % 16))
    return invalid("waft_engine_create: tiles must be multiples of 16 larger than 16 (or 0)");
  if (!(options->max_device_mib >= 0))
    return invalid("waft_engine_create: max_device_mib must not be negative");
  if (options->precision != WAFT_PRECISION_F32 && options->precision != WAFT_PRECISION_F16)
    return invalid(
        "waft_engine_create: precision must be WAFT_PRECISION_F32 or "
        "WAFT_PRECISION_F16");
  return guard([&] {
    EngineOptions o;
    if (options->device) o.device = options->device;
    o.tile_height = options->tile_height;
    o.tile_width = options->tile_width;
    o.max_device_mib = options->max_device_mib;
    o.profile = options->profile != 0;
    o.precision = options->precision == WAFT_PRECISION_F16 ? Precision::F16 : Precision::F32;
    Engine e(model->model, o);
    const std::string name = e.device().platform + " / " + e.device().name;
    *engine = owned(waft_engine{std::move(e), name});
  });
}

void waft_engine_free(waft_engine* engine) {
  delete engine;
}

const char* waft_engine_device_name(const waft_engine* engine) {
  return engine ? engine->device_name.c_str() : "";
}

waft_status waft_image_load(const char* path, waft_image** image) {
  if (!path || !image) return invalid("waft_image_load: path and image must not be NULL");
  *image = nullptr;
  return guard([&] { *image = owned(waft_image{load_image(path)}); });
}

waft_status waft_image_from_rgb(const float* rgb, int height, int width, waft_image** image) {
  if (!rgb || !image) return invalid("waft_image_from_rgb: rgb and image must not be NULL");
  if (height < 1 || width < 1 || height > 65536 || width > 65536)
    return invalid("waft_image_from_rgb: height and width must be from 1 to 65536");
  *image = nullptr;
  return guard([&] {
    Image i;
    i.height = height;
    i.width = width;
    i.rgb.assign(rgb, rgb + size_t(height) * width * 3);
    *image = owned(waft_image{std::move(i)});
  });
}

void waft_image_free(waft_image* image) {
  delete image;
}
int waft_image_height(const waft_image* image) {
  return image ? image->image.height : 0;
}
int waft_image_width(const waft_image* image) {
  return image ? image->image.width : 0;
}

waft_status waft_engine_run(waft_engine* engine, const waft_image* left, const waft_image* right,
                            waft_result** result) {
  if (!engine || !left || !right || !result)
    return invalid("waft_engine_run: engine, images and result must not be NULL");
  *result = nullptr;
  return guard(
      [&] { *result = owned(waft_result{engine->engine.run(left->image, right->image)}); });
}

void waft_result_free(waft_result* result) {
  delete result;
}
int waft_result_height(const waft_result* r) {
  return r ? r->result.height : 0;
}
int waft_result_width(const waft_result* r) {
  return r ? r->result.width : 0;
}
const float* waft_result_disparity(const waft_result* r) {
  return r && !r->result.disparity.empty() ? r->result.disparity.data() : nullptr;
}
const float* waft_result_uncertainty(const waft_result* r) {
  return r && !r->result.uncertainty.empty() ? r->result.uncertainty.data() : nullptr;
}
int waft_result_iterations(const waft_result* r) {
  return r ? r->result.iterations_run : 0;
}
const float* waft_result_iteration_disparity(const waft_result* r, int i) {
  if (!r || i < 0 || size_t(i) >= r->result.iterations.size()) return nullptr;
  return r->result.iterations[size_t(i)].data();
}
int waft_result_stage_count(const waft_result* r) {
  return r ? int(r->result.stages.size()) : 0;
}
const char* waft_result_stage_name(const waft_result* r, int i) {
  if (!r || i < 0 || size_t(i) >= r->result.stages.size()) return nullptr;
  return r->result.stages[size_t(i)].name.c_str();
}
double waft_result_stage_ms(const waft_result* r, int i) {
  if (!r || i < 0 || size_t(i) >= r->result.stages.size()) return -1;
  return r->result.stages[size_t(i)].ms;
}

waft_status waft_write_disparity(const char* path, int height, int width, const float* disparity) {
  if (!path || !disparity) return invalid("waft_write_disparity: path and data must not be NULL");
  if (height < 1 || width < 1) return invalid("waft_write_disparity: empty size");
  return guard([&] {
    write_disparity(path, height, width,
                    std::vector<float>(disparity, disparity + size_t(height) * width));
  });
}

}  // extern "C"
