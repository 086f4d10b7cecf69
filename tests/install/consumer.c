/*
 * consumer.c: an out-of-tree C program built against an installed
 * control-itra (make test-install): through pkg-config and through CMake.
 *
 *   usage: consumer_c PREFIX   (checks that ONNX Runtime came from PREFIX/lib)
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <citra.h>

#define CHECK(call)                                                                         \
  do {                                                                                      \
    citra_status s_ = (call);                                                               \
    if (s_ != CITRA_STATUS_OK) {                                                            \
      fprintf(stderr, "%s: %s: %s\n", #call, citra_status_str(s_), citra_last_error_message()); \
      return 1;                                                                             \
    }                                                                                       \
  } while (0)

int main(int argc, char **argv) {
  const char *prefix = argc > 1 ? argv[1] : NULL;
  char header[32];
  snprintf(header, sizeof header, "%d.%d.%d", CITRA_VERSION_MAJOR, CITRA_VERSION_MINOR, CITRA_VERSION_PATCH);
  if (strcmp(header, citra_version()) != 0) {
    fprintf(stderr, "header %s but library %s\n", header, citra_version());
    return 1;
  }
  citra_model *model = NULL;
  CHECK(citra_model_load_default(&model));
  char ort[4096];
  CHECK(citra_runtime_path(ort, sizeof ort, NULL));
  if (prefix && strncmp(ort, prefix, strlen(prefix)) != 0) {
    fprintf(stderr, "ONNX Runtime loaded from %s, not from the installed %s\n", ort, prefix);
    return 1;
  }
  /* A straight two-lane road, 100 m, and one car with a waypoint. */
  citra_point road[4] = {{0, -4}, {100, -4}, {100, 4}, {0, 4}};
  citra_polygon poly = {road, 4};
  citra_map_geometry g = {.size = sizeof g, .polygons = &poly, .polygon_count = 1};
  citra_map *map = NULL;
  CHECK(citra_map_from_geometry(&g, NULL, &map));
  citra_scene_config cfg = {.size = sizeof cfg};
  CHECK(citra_scene_config_default(&cfg));
  cfg.seed = 1;
  citra_scene *scene = NULL;
  CHECK(citra_scene_new(model, map, &cfg, &scene));
  citra_agent_state s = {10, -2, 0, 5};
  uint64_t id = 0;
  CHECK(citra_scene_add_agent(scene, NULL, &s, CITRA_CONTROL_MODE_MODEL, &id));
  citra_point wp = {60, -2};
  CHECK(citra_scene_set_waypoints(scene, id, &wp, 1));
  for (int t = 0; t < 20; t++) CHECK(citra_scene_step(scene, NULL));
  citra_agent_report r = {.size = sizeof r};
  CHECK(citra_scene_get_agent(scene, id, &r));
  if (!(r.state.x > s.x + 5)) {
    fprintf(stderr, "the car did not move: x %.2f\n", r.state.x);
    return 1;
  }
  printf("consumer_c: control-itra %s, ONNX Runtime %s, car at x %.1f after 2 s: OK\n", citra_version(), ort,
         r.state.x);
  CHECK(citra_scene_free(scene));
  CHECK(citra_map_free(map));
  CHECK(citra_model_free(model));
  return 0;
}
