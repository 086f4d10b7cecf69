/*
 * traffic.c: traffic on any map, placed and routed by the library; this
 * program knows nothing of the map's format.
 *
 * Loads MAP with whichever loader accepts it (SUMO .net.xml, Lanelet2 .osm,
 * control-itra JSON, each plain or gzipped: the program only tries them in
 * turn), samples N spawn states on the map's lanes (citra_map_sample_spawns),
 * gives each car a seeded random route of the lane graph as waypoints
 * (citra_map_route_random), runs the map's own light programs when it has
 * any, steps the embedded default model, prints what happens at each step
 * from the step events (citra_scene_events: no polling of the agents), and
 * writes a PNG of the whole map (citra_map_fit_view).
 *
 *   usage: traffic MAP [--cars N] [--steps T] [--seed S] [--route M] [--png OUT.png] [--quiet]
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "citra.h"

#define CHECK(call)                                                                                      \
  do {                                                                                                   \
    citra_status s_ = (call);                                                                            \
    if (s_ != CITRA_STATUS_OK) {                                                                         \
      fprintf(stderr, "%s failed: %s: %s\n", #call, citra_status_str(s_), citra_last_error_message());  \
      exit(1);                                                                                           \
    }                                                                                                    \
  } while (0)

/* The first loader that accepts the file. */
static citra_map *load_any(const char *path) {
  typedef citra_status (*loader)(const char *, const citra_map_options *, citra_map **);
  static const loader loaders[3] = {citra_map_load_sumo, citra_map_load_lanelet2, citra_map_load_json};
  static const char *names[3] = {"SUMO", "Lanelet2", "JSON"};
  for (int k = 0; k < 3; k++) {
    citra_map *map = NULL;
    if (loaders[k](path, NULL, &map) == CITRA_STATUS_OK) {
      printf("map: %s (read by the %s loader)\n", path, names[k]);
      return map;
    }
  }
  fprintf(stderr, "traffic: no loader reads %s: %s\n", path, citra_last_error_message());
  exit(1);
}

/* Copies an array whose length the library reports: ask, allocate, copy. */
static citra_point *route_of(const citra_map *map, const citra_agent_state *s, double length, uint64_t seed,
                             size_t *n) {
  citra_pose from = {s->x, s->y, s->heading};
  const double spacing = 5.0;
  citra_status st = citra_map_route_random(map, &from, length, seed, spacing, NULL, 0, n);
  if (st != CITRA_STATUS_BUFFER_TOO_SMALL) CHECK(st);
  citra_point *pts = malloc((*n ? *n : 1) * sizeof *pts);
  CHECK(citra_map_route_random(map, &from, length, seed, spacing, pts, *n, n));
  return pts;
}

int main(int argc, char **argv) {
  const char *map_path = NULL, *png = "traffic.png";
  int cars = 20, steps = 200, quiet = 0;
  unsigned long long seed = 1;
  double route_length = 200;
  for (int i = 1; i < argc; i++) {
    if (!strcmp(argv[i], "--cars") && i + 1 < argc) cars = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--steps") && i + 1 < argc) steps = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--seed") && i + 1 < argc) seed = strtoull(argv[++i], NULL, 10);
    else if (!strcmp(argv[i], "--route") && i + 1 < argc) route_length = atof(argv[++i]);
    else if (!strcmp(argv[i], "--png") && i + 1 < argc) png = argv[++i];
    else if (!strcmp(argv[i], "--quiet")) quiet = 1;
    else if (argv[i][0] != '-' && !map_path) map_path = argv[i];
    else map_path = NULL, i = argc;
  }
  if (!map_path || cars < 1 || steps < 1 || !(route_length > 0)) {
    fprintf(stderr, "usage: traffic MAP [--cars N] [--steps T] [--seed S] [--route M] [--png OUT.png] [--quiet]\n");
    return 2;
  }

  citra_map *map = load_any(map_path);
  size_t lanes = 0, lights = 0, programs = 0;
  CHECK(citra_map_lane_count(map, &lanes));
  CHECK(citra_map_light_count(map, &lights));
  CHECK(citra_map_light_program_count(map, &programs));
  printf("  %zu lanes, %zu lights, %zu light programs\n", lanes, lights, programs);

  /* N spawn states on the lanes: seeded, none off road, none overlapping. */
  citra_spawn_options so = {.size = sizeof so};
  CHECK(citra_spawn_options_default(&so));
  so.count = (size_t)cars;
  so.seed = seed;
  so.min_gap = 4.0;
  citra_agent_state *spawns = malloc((size_t)cars * sizeof *spawns);
  size_t placed = 0;
  CHECK(citra_map_sample_spawns(map, &so, spawns, NULL, (size_t)cars, &placed));
  printf("  placed %zu of %d cars\n", placed, cars);

  citra_model *model = NULL;
  CHECK(citra_model_load_default(&model));
  citra_scene_config cfg = {.size = sizeof cfg};
  CHECK(citra_scene_config_default(&cfg));
  cfg.seed = seed;
  citra_scene *scene = NULL;
  CHECK(citra_scene_new(model, map, &cfg, &scene));
  CHECK(citra_model_free(model));
  if (programs > 0) CHECK(citra_scene_run_light_programs(scene, true));

  size_t total_waypoints = 0;
  for (size_t i = 0; i < placed; i++) {
    uint64_t id = 0;
    CHECK(citra_scene_add_agent(scene, NULL, &spawns[i], CITRA_CONTROL_MODE_MODEL, &id));
    size_t n = 0;
    citra_point *wps = route_of(map, &spawns[i], route_length, seed * 1000 + i, &n);
    CHECK(citra_scene_set_waypoints(scene, id, wps, n));
    total_waypoints += n;
    free(wps);
  }
  printf("  routes: %zu waypoints every 5 m, %.0f m each (shorter at dead ends)\n", total_waypoints, route_length);

  /* Step, and read what happened from the step's events. */
  citra_step_rules rules = {.size = sizeof rules};
  CHECK(citra_scene_get_step_rules(scene, &rules));
  size_t capacity = 64, n = 0;
  citra_event *ev = malloc(capacity * sizeof *ev);
  unsigned long long counts[5] = {0};
  static const char *kinds[5] = {"collisions begun", "off road", "red lights run", "waypoints reached",
                                 "target speeds reached"};
  for (int t = 0; t < steps; t++) {
    CHECK(citra_scene_step(scene, NULL));
    citra_status st = citra_scene_events(scene, ev, sizeof *ev, capacity, &n);
    if (st == CITRA_STATUS_BUFFER_TOO_SMALL) { /* n says how many: grow and read again */
      capacity = n;
      ev = realloc(ev, capacity * sizeof *ev);
      st = citra_scene_events(scene, ev, sizeof *ev, capacity, &n);
    }
    CHECK(st);
    for (size_t k = 0; k < n; k++) {
      const citra_event *e = &ev[k];
      if (e->kind < 5) counts[e->kind]++;
      if (quiet || e->kind == CITRA_EVENT_KIND_WAYPOINT_REACHED) continue;
      printf("  [t = %5.1f s] car %llu ", (double)e->step * rules.dt, (unsigned long long)e->agent);
      switch (e->kind) {
        case CITRA_EVENT_KIND_COLLISION:
          printf("collides with car %llu\n", (unsigned long long)e->other_agent);
          break;
        case CITRA_EVENT_KIND_OFF_ROAD:
          printf("leaves the road\n");
          break;
        case CITRA_EVENT_KIND_RED_LIGHT: {
          char light[128];
          if (citra_map_light_id(map, e->index, light, sizeof light, NULL) != CITRA_STATUS_OK) strcpy(light, "?");
          printf("runs red light %s\n", light);
          break;
        }
        case CITRA_EVENT_KIND_TARGET_SPEED_REACHED:
          printf("reaches its target speed\n");
          break;
        default:
          printf("event of kind %u (newer than this program)\n", e->kind);
      }
    }
  }
  printf("after %d steps (%.1f s):", steps, steps * rules.dt);
  for (int k = 0; k < 5; k++) printf("%s %llu %s", k ? "," : "", counts[k], kinds[k]);
  printf("\n");

  citra_view view;
  CHECK(citra_map_fit_view(map, NULL, 1024, 1024, 8, &view));
  CHECK(citra_scene_write_png(scene, &view, png));
  printf("wrote %s (%u x %u, %.2f m per pixel)\n", png, view.width, view.height, view.meters_per_pixel);

  free(ev);
  free(spawns);
  CHECK(citra_scene_free(scene));
  CHECK(citra_map_free(map));
  return 0;
}
