/* Disparity of a stereo pair through the C API: stereo_c MODEL CONFIG LEFT RIGHT OUT.pfm
   (CONFIG may be "" for a converted .safetensors). */
#include <stdio.h>
#include <waft/stereo.h>

static int fail(const char* step, waft_status s) {
  fprintf(stderr, "stereo_c: %s: %s: %s\n", step, waft_status_string(s), waft_last_error());
  return 1;
}

int main(int argc, char** argv) {
  waft_model* model = NULL;
  waft_engine* engine = NULL;
  waft_image *left = NULL, *right = NULL;
  waft_result* result = NULL;
  waft_status s;
  int rc = 1, i;
  if (argc != 6) {
    fprintf(stderr, "usage: stereo_c MODEL CONFIG LEFT RIGHT OUT.pfm\n");
    return 2;
  }
  if ((s = waft_model_load(argv[1], argv[2], &model)) != WAFT_OK) return fail("load", s);
  if ((s = waft_engine_create(model, NULL, &engine)) != WAFT_OK) {
    rc = fail("engine", s);
    goto done;
  }
  if ((s = waft_image_load(argv[3], &left)) != WAFT_OK ||
      (s = waft_image_load(argv[4], &right)) != WAFT_OK) {
    rc = fail("image", s);
    goto done;
  }
  if ((s = waft_engine_run(engine, left, right, &result)) != WAFT_OK) {
    rc = fail("run", s);
    goto done;
  }
  printf("waft-stereo %s on %s: %dx%d, %d iterations\n", waft_version(),
         waft_engine_device_name(engine), waft_result_width(result), waft_result_height(result),
         waft_result_iterations(result));
  for (i = 0; i < waft_result_stage_count(result); ++i)
    printf("  %-16s %8.1f ms\n", waft_result_stage_name(result, i),
           waft_result_stage_ms(result, i));
  if ((s = waft_write_disparity(argv[5], waft_result_height(result), waft_result_width(result),
                                waft_result_disparity(result))) != WAFT_OK) {
    rc = fail("write", s);
    goto done;
  }
  rc = 0;
done:
  waft_result_free(result);
  waft_image_free(left);
  waft_image_free(right);
  waft_engine_free(engine);
  waft_model_free(model);
  return rc;
}
