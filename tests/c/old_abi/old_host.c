/*
 * old_host.c: a host compiled against the PREVIOUS layout of the C API
 * (tests/c/old_abi/citra.h: the agent report and scene config without the
 * fields step events added, no events call), run against today's library.
 * It must keep working: the library reads and writes only the `size` bytes
 * the host declared (checked with guard bytes after every struct, and by
 * AddressSanitizer on exact-size heap blocks) and gives fields the host does
 * not know their defaults.
 *
 *   usage: old_host REPO_ROOT      (built with -Itests/c/old_abi, not -Iinclude)
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "citra.h"

static int checks = 0, failures = 0;
#define EXPECT(cond)                                                                                   \
  do {                                                                                                 \
    checks++;                                                                                          \
    if (!(cond)) {                                                                                     \
      failures++;                                                                                      \
      fprintf(stderr, "%s:%d: expected %s (last error: %s)\n", __FILE__, __LINE__, #cond,             \
              citra_last_error_message());                                                             \
    }                                                                                                  \
  } while (0)
#define EXPECT_OK(call) EXPECT((call) == CITRA_STATUS_OK)

enum { GUARD = 64 };

/* `n` zeroed bytes followed by GUARD bytes of 0xA5 the library must not touch. */
static void *guarded(size_t n) {
  unsigned char *p = malloc(n + GUARD);
  memset(p, 0, n);
  memset(p + n, 0xA5, GUARD);
  return p;
}

static int intact(const void *p, size_t n) {
  const unsigned char *g = (const unsigned char *)p + n;
  for (int k = 0; k < GUARD; k++)
    if (g[k] != 0xA5) return 0;
  return 1;
}

int main(int argc, char **argv) {
  if (argc < 2) {
    fprintf(stderr, "usage: old_host REPO_ROOT\n");
    return 2;
  }
  char path[4096];
  snprintf(path, sizeof path, "%s/onnx/models/fixture.onnx", argv[1]);
  citra_model *model = NULL;
  EXPECT_OK(citra_model_load_file(path, &model));
  citra_model_info *info = guarded(sizeof *info);
  info->size = sizeof *info;
  EXPECT_OK(citra_model_get_info(model, info));
  EXPECT(intact(info, sizeof *info) && info->size == sizeof *info && info->raster_width == 64);

  /* A map from geometry, the options filled by the library's defaults. */
  citra_map_options *mo = guarded(sizeof *mo);
  mo->size = sizeof *mo;
  EXPECT_OK(citra_map_options_default(mo));
  EXPECT(intact(mo, sizeof *mo) && !mo->left_handed);
  citra_point road[4] = {{-200, -7}, {200, -7}, {200, 7}, {-200, 7}};
  citra_polygon poly = {road, 4};
  citra_map_geometry *g = guarded(sizeof *g);
  g->size = sizeof *g;
  g->polygons = &poly;
  g->polygon_count = 1;
  citra_map *map = NULL;
  EXPECT_OK(citra_map_from_geometry(g, mo, &map));

  /* The old scene config: size and seed. Its default fill stays inside it;
   * the scene gets the default of what the host does not know. */
  citra_scene_config *cfg = guarded(sizeof *cfg);
  cfg->size = sizeof *cfg;
  EXPECT_OK(citra_scene_config_default(cfg));
  EXPECT(intact(cfg, sizeof *cfg) && cfg->size == sizeof *cfg && cfg->seed == 0);
  cfg->seed = 3;
  citra_scene *scene = NULL;
  EXPECT_OK(citra_scene_new(model, map, cfg, &scene));
  EXPECT(scene != NULL);

  citra_agent_config *car = guarded(sizeof *car);
  car->size = sizeof *car;
  EXPECT_OK(citra_agent_config_default(car));
  EXPECT(intact(car, sizeof *car) && car->length == 4.5);
  citra_agent_state s = {-60, -3.5, 0, 8};
  uint64_t a = 0, b = 0, h = 0;
  EXPECT_OK(citra_scene_add_agent(scene, car, &s, CITRA_CONTROL_MODE_MODEL, &a));
  citra_point wp[2] = {{-45, -3.5}, {-35, -3.5}};
  EXPECT_OK(citra_scene_set_waypoints(scene, a, wp, 2));
  /* Two host cars on top of each other (a collision), one of them off road. */
  citra_agent_state hs = {100, -30, 0, 0};
  EXPECT_OK(citra_scene_add_agent(scene, NULL, &hs, CITRA_CONTROL_MODE_HOST, &b));
  hs.x = 103;
  EXPECT_OK(citra_scene_add_agent(scene, NULL, &hs, CITRA_CONTROL_MODE_HOST, &h));

  citra_step_timings *t = guarded(sizeof *t);
  for (int k = 0; k < 40; k++) {
    t->size = sizeof *t;
    EXPECT_OK(citra_scene_step(scene, t));
  }
  EXPECT(intact(t, sizeof *t) && t->size == sizeof *t && t->model > 0);

  /* One report in the old layout: its bytes only, size = the old size. */
  citra_agent_report *r = guarded(sizeof *r);
  r->size = sizeof *r;
  EXPECT_OK(citra_scene_get_agent(scene, a, r));
  EXPECT(intact(r, sizeof *r) && r->size == sizeof *r && r->id == a);
  EXPECT(r->waypoints_reached == 2 && r->state.x > -35 && fabs(r->state.y + 3.5) < 1.5);
  r->size = sizeof *r;
  EXPECT_OK(citra_scene_get_agent(scene, b, r));
  EXPECT(intact(r, sizeof *r) && r->collision && r->collided_with == h && r->off_road);
  EXPECT(r->collision_steps == 40 && r->off_road_steps == 40 && r->red_light_violations == 0);

  /* All reports, an array of old-layout reports (the old sizeof as stride). */
  size_t n = 0;
  EXPECT(citra_scene_get_agents(scene, NULL, sizeof(citra_agent_report), 0, &n) == CITRA_STATUS_BUFFER_TOO_SMALL);
  EXPECT(n == 3);
  citra_agent_report *all = guarded(3 * sizeof *all);
  EXPECT_OK(citra_scene_get_agents(scene, all, sizeof *all, 3, &n));
  EXPECT(intact(all, 3 * sizeof *all) && n == 3);
  EXPECT(all[0].id == a && all[1].id == b && all[2].id == h);
  EXPECT(all[0].size == sizeof *all && all[2].size == sizeof *all && all[2].collided_with == b);
  uint64_t steps = 0;
  EXPECT_OK(citra_scene_counts(scene, &steps, &n));
  EXPECT(steps == 40 && n == 3);

  /* A size below the old layout is still refused. */
  r->size = 8;
  EXPECT(citra_scene_get_agent(scene, a, r) == CITRA_STATUS_INVALID_ARGUMENT);

  EXPECT_OK(citra_scene_free(scene));
  EXPECT_OK(citra_map_free(map));
  EXPECT_OK(citra_model_free(model));
  free(info);
  free(mo);
  free(g);
  free(cfg);
  free(car);
  free(t);
  free(r);
  free(all);
  printf("old_host (previous layout, %zu-byte reports against the library's current ones): %d passed, %d failed\n",
         sizeof(citra_agent_report), checks - failures, failures);
  return failures == 0 ? 0 : 1;
}
