/* waft-stereo, the public C API: WAFT-Stereo stereo matching on any OpenCL device.
 *
 *   waft_model* model; waft_engine* engine; waft_image *left, *right; waft_result* result;
 *   if (waft_model_load("DAv2S-4.pth", "DAv2S-4.yaml", &model) != WAFT_OK)
 *     fprintf(stderr, "%s\n", waft_last_error());
 *   waft_engine_create(model, NULL, &engine);   (NULL or "": the default device)
 *   waft_image_load("left.png", &left); waft_image_load("right.png", &right);
 *   waft_engine_run(engine, left, right, &result);
 *   waft_write_disparity("disp.pfm", waft_result_height(result), waft_result_width(result),
 *                        waft_result_disparity(result));
 *   waft_result_free(result); ... waft_model_free(model);
 *
 * Every function returning waft_status catches every error: nothing is thrown across this
 * boundary. On failure the message is kept per thread and read with waft_last_error(). Handles
 * are opaque; each *_free accepts NULL. A model may be shared by engines on several threads; an
 * engine is used from one thread at a time. */
#ifndef WAFT_STEREO_H
#define WAFT_STEREO_H

#include <stddef.h>

#include "waft/export.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum waft_status {
  WAFT_OK = 0,
  WAFT_ERROR_INVALID_ARGUMENT = 1, /* a NULL handle, a bad size, a value out of range */
  WAFT_ERROR_IO = 2,               /* a file that is missing, unreadable or unwritable */
  WAFT_ERROR_FORMAT = 3,           /* a checkpoint, config or image that is malformed or refused */
  WAFT_ERROR_DEVICE = 4,           /* no such OpenCL device, a build or launch failure */
  WAFT_ERROR_OUT_OF_MEMORY = 5,    /* host or device memory exhausted */
  WAFT_ERROR_INTERNAL = 6
} waft_status;

typedef struct waft_model waft_model;
typedef struct waft_engine waft_engine;
typedef struct waft_image waft_image;
typedef struct waft_result waft_result;

WAFT_API const char* waft_version(void);
/* A fixed name for each status ("WAFT_ERROR_IO"). */
WAFT_API const char* waft_status_string(waft_status status);
/* The message of the last failure on this thread ("" when none). */
WAFT_API const char* waft_last_error(void);

/* config: the official YAML, or NULL/"" (a converted file's metadata, else defaults). */
WAFT_API waft_status waft_model_load(const char* path, const char* config, waft_model** model);
WAFT_API void waft_model_free(waft_model* model);
WAFT_API int waft_model_iterations(const waft_model* model);

/* The OpenCL devices (index order of the device option), as "platform / device name"; the
   string stays valid until the next call of waft_device_name on this thread. */
WAFT_API int waft_device_count(void);
WAFT_API const char* waft_device_name(int index);

/* A model with options: iterations < 0 and max_disp <= 0 keep the config's values. */
WAFT_API waft_status waft_model_load_ex(const char* path, const char* config, int iterations,
                                        double max_disp, waft_model** model);

/* Engine options; waft_engine_options_default() gives the defaults. */
typedef struct waft_engine_options {
  const char* device; /* index or name substring; NULL/"": the default device */
  int tile_height;    /* overlapping tiles (multiples of 16); 0: the whole input */
  int tile_width;
  double max_device_mib; /* memory to plan for; 0: 90 % of the device's (then tiles) */
  int profile;           /* non-zero: per-stage device times in results */
  int precision; /* storage of weights and activations: WAFT_PRECISION_F32 or WAFT_PRECISION_F16
                    (half storage, float arithmetic: half the device memory) */
} waft_engine_options;
#define WAFT_PRECISION_F32 0
#define WAFT_PRECISION_F16 1

WAFT_API waft_engine_options waft_engine_options_default(void);
WAFT_API waft_status waft_engine_create_ex(const waft_model* model,
                                           const waft_engine_options* options,
                                           waft_engine** engine);

/* device: index or name substring, NULL/"": WAFT_DEVICE, else the first GPU, else CPU. */
WAFT_API waft_status waft_engine_create(const waft_model* model, const char* device,
                                        waft_engine** engine);
WAFT_API void waft_engine_free(waft_engine* engine);
/* "platform / device name" of the engine's device (valid while the engine lives). */
WAFT_API const char* waft_engine_device_name(const waft_engine* engine);

WAFT_API waft_status waft_image_load(const char* path, waft_image** image);
/* rgb: [height, width, 3] floats 0..255, copied. */
WAFT_API waft_status waft_image_from_rgb(const float* rgb, int height, int width,
                                         waft_image** image);
WAFT_API void waft_image_free(waft_image* image);
WAFT_API int waft_image_height(const waft_image* image);
WAFT_API int waft_image_width(const waft_image* image);

WAFT_API waft_status waft_engine_run(waft_engine* engine, const waft_image* left,
                                     const waft_image* right, waft_result** result);
WAFT_API void waft_result_free(waft_result* result);
WAFT_API int waft_result_height(const waft_result* result);
WAFT_API int waft_result_width(const waft_result* result);
/* [height, width] floats, valid while the result lives. */
WAFT_API const float* waft_result_disparity(const waft_result* result);
/* [height, width] in 0..1, NULL when no iteration ran. */
WAFT_API const float* waft_result_uncertainty(const waft_result* result);
WAFT_API int waft_result_iterations(const waft_result* result);
/* The disparity after iteration i (0-based), NULL when i is out of range. */
WAFT_API const float* waft_result_iteration_disparity(const waft_result* result, int i);
WAFT_API int waft_result_stage_count(const waft_result* result);
/* Stage i's name and device milliseconds; NULL / -1 when i is out of range. */
WAFT_API const char* waft_result_stage_name(const waft_result* result, int i);
WAFT_API double waft_result_stage_ms(const waft_result* result, int i);

/* .pfm, .npy or 16-bit .png by extension, through a temporary file. */
WAFT_API waft_status waft_write_disparity(const char* path, int height, int width,
                                          const float* disparity);

#ifdef __cplusplus
}
#endif

#endif
