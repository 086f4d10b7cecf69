/*
 * minimal.c: the smallest complete use of control-itra.
 *
 * Builds a four-way junction from geometry (as a game engine would), loads
 * the embedded default model, adds agents with waypoints and target speeds
 * plus one host-driven car, steps 20 s at 10 Hz, prints progress and
 * infractions, and writes a PNG of the final scene.
 *
 *   usage: minimal [out.png]
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "citra.h"

static const double PI = 3.14159265358979323846;

#define CHECK(call)                                                              \
  do {                                                                           \
    citra_status s_ = (call);                                                    \
    if (s_ != CITRA_STATUS_OK) {                                                 \
      fprintf(stderr, "%s failed: %s: %s\n", #call, citra_status_str(s_),       \
              citra_last_error_message());                                       \
      exit(1);                                                                   \
    }                                                                            \
  } while (0)

/* Two crossing roads, 14 m wide (two lanes each way), 200 m long. */
static citra_map *make_junction(void) {
  citra_point ew[4] = {{-100, -7}, {100, -7}, {100, 7}, {-100, 7}};
  citra_point ns[4] = {{-7, -100}, {7, -100}, {7, 100}, {-7, 100}};
  citra_polygon polys[2] = {{ew, 4}, {ns, 4}};
  citra_point centre_ew[2] = {{-100, 0}, {-7, 0}};
  citra_point centre_ew2[2] = {{7, 0}, {100, 0}};
  citra_point centre_ns[2] = {{0, -100}, {0, -7}};
  citra_point centre_ns2[2] = {{0, 7}, {0, 100}};
  citra_polyline lines[4] = {{centre_ew, 2, CITRA_BOUNDARY_KIND_SOLID},
                             {centre_ew2, 2, CITRA_BOUNDARY_KIND_SOLID},
                             {centre_ns, 2, CITRA_BOUNDARY_KIND_SOLID},
                             {centre_ns2, 2, CITRA_BOUNDARY_KIND_SOLID}};
  /* Eastbound traffic stops at x = -8 under light "west". */
  citra_stop_line stops[2] = {
      {{-8, -7}, {-8, 0}, {1, 0}, "west"},
      {{8, 0}, {8, 7}, {-1, 0}, "east"},
  };
  citra_map_geometry g = {.size = sizeof g, .polygons = polys, .polygon_count = 2, .boundaries = lines,
                          .boundary_count = 4, .stop_lines = stops, .stop_line_count = 2};
  citra_map *map = NULL;
  CHECK(citra_map_from_geometry(&g, NULL, &map));
  return map;
}

int main(int argc, char **argv) {
  const char *png = argc > 1 ? argv[1] : "minimal.png";
  printf("control-itra %s (header %d.%d.%d)\n", citra_version(), CITRA_VERSION_MAJOR,
         CITRA_VERSION_MINOR, CITRA_VERSION_PATCH);

  citra_model *model = NULL;
  CHECK(citra_model_load_default(&model));
  char variant[64];
  CHECK(citra_model_variant(model, variant, sizeof variant, NULL));
  printf("model: embedded default, variant '%s'\n", variant);

  citra_map *map = make_junction();
  /* Structs that may grow carry their size; _default fills the rest. */
  citra_scene_config cfg = {.size = sizeof cfg};
  CHECK(citra_scene_config_default(&cfg));
  cfg.seed = 42;
  citra_scene *scene = NULL;
  CHECK(citra_scene_new(model, map, &cfg, &scene));
  /* The scene holds its own references: the handles can go now. */
  CHECK(citra_model_free(model));
  CHECK(citra_map_free(map));

  citra_agent_config car = {.size = sizeof car};
  CHECK(citra_agent_config_default(&car));

  /* Agent 1: eastbound, turns left (north) through the junction. */
  uint64_t a1, a2, a3, host;
  citra_agent_state s1 = {-60, -3.5, 0, 8};
  CHECK(citra_scene_add_agent(scene, &car, &s1, CITRA_CONTROL_MODE_MODEL, &a1));
  citra_point wp1[4] = {{-30, -3.5}, {-4, -2}, {3.5, 6}, {3.5, 40}};
  CHECK(citra_scene_set_waypoints(scene, a1, wp1, 4));

  /* Agent 2: westbound, told to slow to 4 m/s. */
  citra_agent_state s2 = {60, 3.5, PI, 10};
  CHECK(citra_scene_add_agent(scene, &car, &s2, CITRA_CONTROL_MODE_MODEL, &a2));
  CHECK(citra_scene_set_target_speed(scene, a2, 4.0));

  /* Agent 3: northbound, no controls: the model's prior. */
  citra_agent_state s3 = {-3.5, -60, PI / 2, 6};
  CHECK(citra_scene_add_agent(scene, &car, &s3, CITRA_CONTROL_MODE_MODEL, &a3));

  /* A host-driven car parked on the southbound side, seen by the others. */
  citra_agent_state sh = {3.5, 50, -PI / 2, 0};
  CHECK(citra_scene_add_agent(scene, &car, &sh, CITRA_CONTROL_MODE_HOST, &host));

  CHECK(citra_scene_set_light_state(scene, "west", CITRA_LIGHT_STATE_GREEN));
  CHECK(citra_scene_set_light_state(scene, "east", CITRA_LIGHT_STATE_RED));

  citra_agent_report reports[8];
  citra_event events[32];
  size_t n = 0;
  for (int step = 1; step <= 200; step++) {
    CHECK(citra_scene_step(scene, NULL));
    /* What happened at this step: one call, no polling of every agent. */
    CHECK(citra_scene_events(scene, events, sizeof events[0], 32, &n));
    for (size_t i = 0; i < n; i++) {
      const citra_event *e = &events[i];
      switch (e->kind) {
        case CITRA_EVENT_KIND_COLLISION:
          printf("  [t = %4.1f s] agent %llu collides with agent %llu\n", step * 0.1, (unsigned long long)e->agent,
                 (unsigned long long)e->other_agent);
          break;
        case CITRA_EVENT_KIND_OFF_ROAD:
          printf("  [t = %4.1f s] agent %llu leaves the road\n", step * 0.1, (unsigned long long)e->agent);
          break;
        case CITRA_EVENT_KIND_RED_LIGHT:
          printf("  [t = %4.1f s] agent %llu runs red light %zu\n", step * 0.1, (unsigned long long)e->agent, e->index);
          break;
        case CITRA_EVENT_KIND_WAYPOINT_REACHED:
          printf("  [t = %4.1f s] agent %llu reaches waypoint %zu\n", step * 0.1, (unsigned long long)e->agent, e->index);
          break;
        case CITRA_EVENT_KIND_TARGET_SPEED_REACHED:
          printf("  [t = %4.1f s] agent %llu reaches its target speed\n", step * 0.1, (unsigned long long)e->agent);
          break;
        default:
          break; /* a kind from a later version */
      }
    }
    if (step % 50 == 0) {
      CHECK(citra_scene_get_agents(scene, reports, sizeof reports[0], 8, &n));
      printf("t = %4.1f s\n", step * 0.1);
      for (size_t i = 0; i < n; i++) {
        const citra_agent_report *r = &reports[i];
        printf("  agent %llu %s: (%7.2f, %7.2f) v %5.2f m/s  waypoints %llu/%llu",
               (unsigned long long)r->id, r->mode == CITRA_CONTROL_MODE_HOST ? "host " : "model",
               r->state.x, r->state.y, r->state.speed, (unsigned long long)r->waypoints_reached,
               (unsigned long long)r->waypoints_total);
        if (r->has_target_speed)
          printf("  target %.1f %s", r->target_speed, r->target_speed_ever_reached ? "reached" : "not yet");
        printf("  infractions: collision %llu off-road %llu red-light %llu\n",
               (unsigned long long)r->collision_steps, (unsigned long long)r->off_road_steps,
               (unsigned long long)r->red_light_violations);
      }
    }
  }
  citra_view view = {.center_x = 0, .center_y = 0, .meters_per_pixel = 0.25, .width = 600, .height = 600};
  CHECK(citra_scene_write_png(scene, &view, png));
  printf("wrote %s\n", png);
  CHECK(citra_scene_free(scene));
  return 0;
}
