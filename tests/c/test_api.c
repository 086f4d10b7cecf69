/*
 * test_api.c: the C API from C, under AddressSanitizer and UBSan.
 * Error paths (NULL, unknown ids, NaN, small buffers, double free), a short
 * run with the fixture model and the rendering calls.
 *
 *   usage: test_api REPO_ROOT
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "citra.h"

#define PI 3.14159265358979323846

static int failures = 0;
static int checks = 0;

#define EXPECT(cond)                                                           \
  do {                                                                         \
    checks++;                                                                  \
    if (!(cond)) {                                                             \
      failures++;                                                              \
      fprintf(stderr, "%s:%d: expected %s (last error: %s)\n", __FILE__,       \
              __LINE__, #cond, citra_last_error_message());                    \
    }                                                                          \
  } while (0)

#define EXPECT_STATUS(call, want) EXPECT((call) == (want))

static citra_map *road(void) {
  citra_point pts[4] = {{-200, -8}, {200, -8}, {200, 8}, {-200, 8}};
  citra_polygon poly = {pts, 4};
  citra_point line[2] = {{-200, 0}, {200, 0}};
  citra_polyline boundary = {line, 2, CITRA_BOUNDARY_KIND_DASHED};
  citra_stop_line stop = {{0, -8}, {0, 0}, {1, 0}, "L"};
  citra_map_geometry g = {.size = sizeof g, .polygons = &poly, .polygon_count = 1, .boundaries = &boundary,
                          .boundary_count = 1, .stop_lines = &stop, .stop_line_count = 1};
  citra_map *map = NULL;
  EXPECT_STATUS(citra_map_from_geometry(&g, NULL, &map), CITRA_STATUS_OK);
  return map;
}

/* Lanes handed over with host geometry: road() with an eastbound lane in
 * two parts (the first one's successor is the second) and a westbound one;
 * a route crosses from the first part into the second, and a lane index
 * out of range is refused naming the lane. */
static void geometry_lanes(void) {
  citra_point pts[4] = {{-200, -8}, {200, -8}, {200, 8}, {-200, 8}};
  citra_polygon poly = {pts, 4};
  citra_point east_a[2] = {{-200, -4}, {0, -4}}, east_b[2] = {{0, -4}, {200, -4}}, west[2] = {{200, 4}, {-200, 4}};
  size_t to_b = 1;
  citra_lane ls[3] = {
      {.id = "east_a", .points = east_a, .len = 2, .width = 8, .speed_limit = 13.9, .successors = &to_b,
       .successor_count = 1, .left = -1, .right = -1},
      {.id = "east_b", .points = east_b, .len = 2, .width = 8, .left = -1, .right = -1},
      {.id = NULL, .points = west, .len = 2, .width = 8, .left = -1, .right = -1},
  };
  citra_yield_line give_way = {{100, -8}, {100, 0}, {1, 0}, 1.0};
  citra_map_geometry g = {.size = sizeof g, .polygons = &poly, .polygon_count = 1, .lanes = ls, .lane_count = 3,
                          .yield_lines = &give_way, .yield_line_count = 1};
  citra_map *map = NULL;
  EXPECT_STATUS(citra_map_from_geometry(&g, NULL, &map), CITRA_STATUS_OK);
  size_t n = 0, west_index = 9;
  EXPECT_STATUS(citra_map_lane_count(map, &n), CITRA_STATUS_OK);
  EXPECT(n == 3);
  EXPECT_STATUS(citra_map_lane_find(map, "2", &west_index), CITRA_STATUS_OK);  /* NULL id: its index */
  EXPECT(west_index == 2);
  citra_pose from = {-150, -4, 0}, to = {150, -4, 0};
  citra_point wps[64];
  size_t len = 0;
  EXPECT_STATUS(citra_map_route_poses(map, &from, &to, 10.0, wps, 64, &len), CITRA_STATUS_OK);
  EXPECT(len >= 29 && len <= 31 && fabs(wps[len - 1].x - 150) < 1e-9 && fabs(wps[len - 1].y + 4) < 1e-9);
  citra_map_free(map);
  ls[0].successors = &(size_t){5};
  map = NULL;
  EXPECT_STATUS(citra_map_from_geometry(&g, NULL, &map), CITRA_STATUS_MAP_FORMAT);
  EXPECT(map == NULL && strstr(citra_last_error_message(), "lane 0 ('east_a') refers to lane 5 of 3") != NULL);
}

/* Lanes and location queries on the JSON fixture with lanes
 * (tests/fixtures/maps/lanes.json: two eastbound lanes, each in two parts). */
static void lanes(const char *root, citra_map *no_lanes) {
  char path[4096];
  snprintf(path, sizeof path, "%s/tests/fixtures/maps/lanes.json", root);
  citra_map *map = NULL;
  EXPECT_STATUS(citra_map_load_json(path, NULL, &map), CITRA_STATUS_OK);
  size_t n = 0;
  EXPECT_STATUS(citra_map_lane_count(map, &n), CITRA_STATUS_OK);
  EXPECT(n == 4);

  size_t left_a = 0;
  EXPECT_STATUS(citra_map_lane_find(map, "left_a", &left_a), CITRA_STATUS_OK);
  EXPECT_STATUS(citra_map_lane_find(map, "nope", &left_a), CITRA_STATUS_NOT_FOUND);
  citra_lane_info info = {.size = sizeof info};
  EXPECT_STATUS(citra_map_lane_info(map, left_a, &info), CITRA_STATUS_OK);
  EXPECT(info.size == sizeof info && info.point_count == 3 && info.successor_count == 1);
  EXPECT(info.has_right && !info.has_left && fabs(info.length - 50.0) < 1e-9);
  EXPECT(isnan(info.speed_limit));
  citra_lane_info unsized = {.size = 0};
  EXPECT_STATUS(citra_map_lane_info(map, 0, &unsized), CITRA_STATUS_INVALID_ARGUMENT);
  EXPECT_STATUS(citra_map_lane_info(map, 4, &info), CITRA_STATUS_INVALID_ARGUMENT);

  /* Ask for the size, then fill. */
  size_t len = 0;
  EXPECT_STATUS(citra_map_lane_points(map, left_a, NULL, 0, &len), CITRA_STATUS_BUFFER_TOO_SMALL);
  EXPECT(len == info.point_count);
  citra_point *pts = malloc(len * sizeof *pts);
  EXPECT_STATUS(citra_map_lane_points(map, left_a, pts, len, &len), CITRA_STATUS_OK);
  EXPECT(pts[1].x == 25.0 && pts[1].y == 5.25);
  free(pts);
  size_t next[4];
  EXPECT_STATUS(citra_map_lane_successors(map, left_a, next, 4, &len), CITRA_STATUS_OK);
  EXPECT(len == 1);
  EXPECT_STATUS(citra_map_lane_predecessors(map, next[0], next, 4, &len), CITRA_STATUS_OK);
  EXPECT(len == 1 && next[0] == left_a);
  char id[4];
  EXPECT_STATUS(citra_map_lane_id(map, left_a, id, sizeof id, &len), CITRA_STATUS_BUFFER_TOO_SMALL);
  EXPECT(len == 6);

  citra_pose pose = {30, 4.75, 0.1};
  citra_lane_position at = {0};
  EXPECT_STATUS(citra_map_nearest_lane(map, &pose, PI / 2, &at), CITRA_STATUS_OK);
  EXPECT(at.lane == left_a && fabs(at.s - 30) < 1e-9 && fabs(at.lateral_offset + 0.5) < 1e-9);
  citra_pose west = {30, 4.75, PI};
  EXPECT_STATUS(citra_map_nearest_lane(map, &west, PI / 2, &at), CITRA_STATUS_NOT_FOUND);
  citra_pose bad = {NAN, 0, 0};
  EXPECT_STATUS(citra_map_nearest_lane(map, &bad, PI, &at), CITRA_STATUS_INVALID_ARGUMENT);
  citra_pose on_lane;
  EXPECT_STATUS(citra_map_lane_pose_at(map, left_a, 10, &on_lane), CITRA_STATUS_OK);
  EXPECT(on_lane.x == 10 && on_lane.y == 5.25 && on_lane.heading == 0);

  bool on = false;
  EXPECT_STATUS(citra_map_point_on_road(map, 50, 7.3, &on), CITRA_STATUS_OK);
  EXPECT(on); /* within the step's 0.5 m */
  EXPECT_STATUS(citra_map_point_on_road(map, 50, 8, &on), CITRA_STATUS_OK);
  EXPECT(!on);
  citra_box car = {50, 5.25, 0, 4.5, 1.9};
  EXPECT_STATUS(citra_map_box_on_road(map, &car, &on), CITRA_STATUS_OK);
  EXPECT(on);
  citra_box across = {50, 5.25, PI / 2, 9, 1.9};
  EXPECT_STATUS(citra_map_box_on_road(map, &across, &on), CITRA_STATUS_OK);
  EXPECT(!on);

  citra_light_stop_line stops[2];
  EXPECT_STATUS(citra_map_light_stop_lines(map, 0, stops, 1, &len), CITRA_STATUS_BUFFER_TOO_SMALL);
  EXPECT(len == 2);
  EXPECT_STATUS(citra_map_light_stop_lines(map, 0, stops, 2, &len), CITRA_STATUS_OK);
  EXPECT(stops[0].direction.x == 1 && stops[1].a.y == 3.5);
  citra_point where;
  EXPECT_STATUS(citra_map_light_position(map, 0, &where), CITRA_STATUS_OK);
  EXPECT(where.x == 48 && where.y == 3.5);
  EXPECT_STATUS(citra_map_light_position(map, 1, &where), CITRA_STATUS_INVALID_ARGUMENT);

  /* Spawns: defaults first (size set), then change what is needed. */
  citra_spawn_options so = {.size = sizeof so};
  EXPECT_STATUS(citra_spawn_options_default(&so), CITRA_STATUS_OK);
  EXPECT(so.count == 1 && isnan(so.speed) && so.length == 4.5);
  so.count = 8;
  so.seed = 3;
  so.speed = 5.0;
  citra_agent_state placed[8];
  size_t placed_lanes[8];
  EXPECT_STATUS(citra_map_sample_spawns(map, &so, placed, placed_lanes, 7, &len), CITRA_STATUS_BUFFER_TOO_SMALL);
  EXPECT(len == 8);
  EXPECT_STATUS(citra_map_sample_spawns(map, &so, placed, placed_lanes, 8, &len), CITRA_STATUS_OK);
  EXPECT(len == 8);
  for (size_t i = 0; i < len; i++) {
    citra_box body = {placed[i].x, placed[i].y, placed[i].heading, so.length, so.width};
    EXPECT_STATUS(citra_map_box_on_road(map, &body, &on), CITRA_STATUS_OK);
    EXPECT(on && placed[i].speed == 5.0 && placed_lanes[i] < n);
  }

  /* Routes: ask for the number of waypoints, then fill. */
  EXPECT_STATUS(citra_map_route_lanes(map, 0, 10, 1, 30, 10, NULL, 0, &len), CITRA_STATUS_BUFFER_TOO_SMALL);
  EXPECT(len == 7);
  citra_point route[64];
  EXPECT_STATUS(citra_map_route_lanes(map, 0, 10, 1, 30, 10, route, 64, &len), CITRA_STATUS_OK);
  EXPECT(len == 7 && route[0].x == 20 && route[6].x == 80);
  citra_pose start = {10, 1.5, 0}, goal = {80, 5, 0};
  EXPECT_STATUS(citra_map_route_poses(map, &start, &goal, 5, route, 64, &len), CITRA_STATUS_OK);
  EXPECT(len > 0 && route[len - 1].x == 80 && route[len - 1].y == 5.25);
  EXPECT_STATUS(citra_map_route_lanes(map, 1, 30, 1, 10, 10, route, 64, &len), CITRA_STATUS_NOT_FOUND);
  EXPECT_STATUS(citra_map_route_random(map, &start, 30, 1, 10, route, 64, &len), CITRA_STATUS_OK);
  EXPECT(len == 3 && route[2].x == 40);
  EXPECT_STATUS(citra_map_free(map), CITRA_STATUS_OK);

  /* Geometry from a host has no lanes: the lane queries say so. */
  EXPECT_STATUS(citra_map_lane_count(no_lanes, &n), CITRA_STATUS_OK);
  EXPECT(n == 0);
  EXPECT_STATUS(citra_map_nearest_lane(no_lanes, &pose, PI, &at), CITRA_STATUS_NOT_FOUND);
  EXPECT_STATUS(citra_map_point_on_road(no_lanes, 0, 0, &on), CITRA_STATUS_OK);
  EXPECT(on);
  citra_agent_state none[1];
  EXPECT_STATUS(citra_map_sample_spawns(no_lanes, NULL, none, NULL, 1, &len), CITRA_STATUS_OK);
  EXPECT(len == 0);
}

/* Gzipped maps load through every loader (issue 12 item 8); a truncated
 * gzip is a format error naming the file. */
static void gzipped(const char *root) {
  static const char *names[3] = {"tiny.net.xml.gz", "tiny.osm.gz", "lanes.json.gz"};
  typedef citra_status (*loader)(const char *, const citra_map_options *, citra_map **);
  loader loaders[3] = {citra_map_load_sumo, citra_map_load_lanelet2, citra_map_load_json};
  char path[4096];
  for (int k = 0; k < 3; k++) {
    snprintf(path, sizeof path, "%s/tests/fixtures/maps/%s", root, names[k]);
    citra_map *map = NULL;
    EXPECT_STATUS(loaders[k](path, NULL, &map), CITRA_STATUS_OK);
    size_t n = 0;
    EXPECT_STATUS(citra_map_lane_count(map, &n), CITRA_STATUS_OK);
    EXPECT(n > 0);
    EXPECT_STATUS(citra_map_free(map), CITRA_STATUS_OK);
  }
  snprintf(path, sizeof path, "%s/tests/fixtures/maps/bad_truncated.net.xml.gz", root);
  citra_map *bad = NULL;
  EXPECT_STATUS(citra_map_load_sumo(path, NULL, &bad), CITRA_STATUS_MAP_FORMAT);
  EXPECT(bad == NULL && strstr(citra_last_error_message(), "bad_truncated.net.xml.gz") != NULL);
}

/* Host-action agents: the host gives acceleration and steering, the step
 * integrates them with the library's bicycle and the model's limits. */
static void host_actions(citra_model *model, citra_map *map, const citra_model_info *info) {
  citra_scene_config cfg = {.size = sizeof cfg};
  EXPECT_STATUS(citra_scene_config_default(&cfg), CITRA_STATUS_OK);
  cfg.seed = 9;
  citra_scene *scene = NULL;
  EXPECT_STATUS(citra_scene_new(model, map, &cfg, &scene), CITRA_STATUS_OK);
  citra_agent_config body = {.size = sizeof body, .length = 4.6, .width = 1.9, .rear_axle_offset = 1.5};
  citra_agent_state s0 = {-150, -4, 0, 5};
  uint64_t car = 0, other = 0;
  EXPECT_STATUS(citra_scene_add_agent(scene, &body, &s0, CITRA_CONTROL_MODE_HOST_ACTION, &car), CITRA_STATUS_OK);
  citra_agent_state s1 = {-100, -4, 0, 5};
  EXPECT_STATUS(citra_scene_add_agent(scene, NULL, &s1, CITRA_CONTROL_MODE_MODEL, &other), CITRA_STATUS_OK);

  citra_agent_action held = {9, 9};
  EXPECT_STATUS(citra_scene_get_agent_action(scene, car, &held), CITRA_STATUS_OK);
  EXPECT(held.acceleration == 0 && held.steering == 0); /* the zero action on entry */
  citra_agent_action act = {100, 0.05};                 /* beyond max_acceleration: clamped */
  EXPECT_STATUS(citra_scene_set_agent_action(scene, car, &act), CITRA_STATUS_OK);
  EXPECT_STATUS(citra_scene_get_agent_action(scene, car, &held), CITRA_STATUS_OK);
  EXPECT(held.acceleration == info->max_acceleration && held.steering == 0.05);

  /* Errors leave the held action as it was. */
  citra_agent_action nan_act = {NAN, 0};
  EXPECT_STATUS(citra_scene_set_agent_action(scene, car, &nan_act), CITRA_STATUS_INVALID_ARGUMENT);
  EXPECT_STATUS(citra_scene_set_agent_action(scene, car, NULL), CITRA_STATUS_NULL_POINTER);
  EXPECT_STATUS(citra_scene_set_agent_action(scene, other, &act), CITRA_STATUS_INVALID_ARGUMENT);
  EXPECT(strstr(citra_last_error_message(), "model-driven") != NULL);
  EXPECT_STATUS(citra_scene_set_agent_action(scene, 4242, &act), CITRA_STATUS_NOT_FOUND);
  EXPECT_STATUS(citra_scene_get_agent_action(scene, other, &held), CITRA_STATUS_INVALID_ARGUMENT);
  uint64_t both[2] = {car, other};
  citra_agent_action two[2] = {{0, 0}, {0, 0}};
  EXPECT_STATUS(citra_scene_set_agent_actions(scene, both, two, 2), CITRA_STATUS_INVALID_ARGUMENT);
  EXPECT_STATUS(citra_scene_get_agent_action(scene, car, &held), CITRA_STATUS_OK);
  EXPECT(held.acceleration == info->max_acceleration);

  /* Ten steps of the held action, integrated here the same way. */
  double x = s0.x, y = s0.y, psi = s0.heading, v = s0.speed;
  for (int i = 0; i < 10; i++) {
    EXPECT_STATUS(citra_scene_step(scene, NULL), CITRA_STATUS_OK);
    v = fmin(fmax(v + held.acceleration * 0.1, 0), info->max_speed);
    x += v * cos(psi + held.steering) * 0.1;
    y += v * sin(psi + held.steering) * 0.1;
    psi += v / body.rear_axle_offset * sin(held.steering) * 0.1;
  }
  citra_agent_report r = {.size = sizeof r};
  EXPECT_STATUS(citra_scene_get_agent(scene, car, &r), CITRA_STATUS_OK);
  EXPECT(r.mode == CITRA_CONTROL_MODE_HOST_ACTION);
  EXPECT(fabs(r.state.x - x) < 1e-9 && fabs(r.state.y - y) < 1e-9 && fabs(r.state.heading - psi) < 1e-9 &&
         fabs(r.state.speed - v) < 1e-9);

  /* Back to host-driven and in again: the zero action. */
  uint64_t one[1] = {car};
  citra_agent_action brake[1] = {{-3, 0}};
  EXPECT_STATUS(citra_scene_set_agent_actions(scene, one, brake, 1), CITRA_STATUS_OK);
  EXPECT_STATUS(citra_scene_set_control_mode(scene, car, CITRA_CONTROL_MODE_HOST), CITRA_STATUS_OK);
  EXPECT_STATUS(citra_scene_set_control_mode(scene, car, CITRA_CONTROL_MODE_HOST_ACTION), CITRA_STATUS_OK);
  EXPECT_STATUS(citra_scene_get_agent_action(scene, car, &held), CITRA_STATUS_OK);
  EXPECT(held.acceleration == 0 && held.steering == 0);
  EXPECT_STATUS(citra_scene_free(scene), CITRA_STATUS_OK);
}

/* Light programs onto a Lanelet2 map (issue 12 item 5): torchdrivesim's
 * controller, matched by stop line, then run by a scene. */
static void light_programs(const char *root) {
  char path[4096];
  snprintf(path, sizeof path, "%s/tests/fixtures/maps/tiny.osm", root);
  citra_map_options mo = {.size = sizeof mo};
  EXPECT_STATUS(citra_map_options_default(&mo), CITRA_STATUS_OK);
  EXPECT(!mo.left_handed && mo.origin_lat == 0 && mo.origin_lon == 0);
  mo.left_handed = true;
  citra_map *base = NULL;
  EXPECT_STATUS(citra_map_load_lanelet2(path, &mo, &base), CITRA_STATUS_OK);
  uint32_t st[1] = {99};
  EXPECT_STATUS(citra_map_light_states_at(base, 0, st, 1), CITRA_STATUS_OK);
  EXPECT(st[0] == CITRA_LIGHT_STATE_OFF); /* Lanelet2 lights start off */

  citra_light_program_options lo = {.size = sizeof lo};
  EXPECT_STATUS(citra_light_program_options_default(&lo), CITRA_STATUS_OK);
  EXPECT(lo.format == CITRA_LIGHT_PROGRAM_FORMAT_CITRA && lo.match_radius == 3.0 && lo.offsets == NULL);
  lo.format = CITRA_LIGHT_PROGRAM_FORMAT_TORCHDRIVESIM;
  lo.left_handed = true;
  snprintf(path, sizeof path, "%s/tests/fixtures/maps/tiny_traffic_light_controller.json", root);
  citra_map *lit = NULL;
  EXPECT_STATUS(citra_map_load_light_programs(base, path, &lo, &lit), CITRA_STATUS_OK);
  EXPECT_STATUS(citra_map_free(base), CITRA_STATUS_OK);
  size_t n = 0, prog = 9;
  EXPECT_STATUS(citra_map_light_program_count(lit, &n), CITRA_STATUS_OK);
  EXPECT(n == 2);
  EXPECT_STATUS(citra_map_light_program_of(lit, 0, &prog), CITRA_STATUS_OK);
  EXPECT(prog == 0);
  EXPECT_STATUS(citra_map_light_states_at(lit, 0, st, 1), CITRA_STATUS_OK);
  EXPECT(st[0] == CITRA_LIGHT_STATE_RED);
  EXPECT_STATUS(citra_map_light_states_at(lit, 2.0, st, 1), CITRA_STATUS_OK);
  EXPECT(st[0] == CITRA_LIGHT_STATE_GREEN);
  EXPECT_STATUS(citra_map_light_states_at(lit, 0, st, 0), CITRA_STATUS_BUFFER_TOO_SMALL);

  /* A scene on the new map runs them as on a SUMO net. */
  citra_raster_spec raster = {sizeof raster, 64, 64, 0.5, 32, 32, "drivable_area"};
  citra_scene *scene = NULL;
  EXPECT_STATUS(citra_scene_new_render_only(lit, &raster, NULL, &scene), CITRA_STATUS_OK);
  EXPECT_STATUS(citra_scene_run_light_programs(scene, true), CITRA_STATUS_OK);
  for (int k = 0; k < 30; k++) EXPECT_STATUS(citra_scene_step(scene, NULL), CITRA_STATUS_OK);
  EXPECT_STATUS(citra_scene_free(scene), CITRA_STATUS_OK);

  /* Errors leave *out alone. */
  citra_map *none = NULL;
  lo.format = 42;
  EXPECT_STATUS(citra_map_load_light_programs(lit, path, &lo, &none), CITRA_STATUS_INVALID_ARGUMENT);
  EXPECT(none == NULL);
  EXPECT_STATUS(citra_map_load_light_programs(lit, "/no/such/programs.json", NULL, &none), CITRA_STATUS_IO);
  EXPECT(none == NULL);
  EXPECT_STATUS(citra_map_free(lit), CITRA_STATUS_OK);
}

/* Many scenes in one call (citra_scene_step_many): the same results as
 * stepping each alone with the same seed; bad lists refused whole. */
static citra_scene *seeded_scene(citra_model *model, citra_map *map, uint64_t seed) {
  citra_scene_config cfg = {.size = sizeof cfg};
  EXPECT_STATUS(citra_scene_config_default(&cfg), CITRA_STATUS_OK);
  cfg.seed = seed;
  citra_scene *scene = NULL;
  EXPECT_STATUS(citra_scene_new(model, map, &cfg, &scene), CITRA_STATUS_OK);
  for (int k = 0; k < 4; k++) {
    citra_agent_state s = {-120 + 15 * k + (double)(seed % 3), -4, 0, 4 + k};
    uint64_t id = 0;
    EXPECT_STATUS(citra_scene_add_agent(scene, NULL, &s, CITRA_CONTROL_MODE_MODEL, &id), CITRA_STATUS_OK);
  }
  return scene;
}

static void step_many(citra_model *model, citra_map *map) {
  enum { N = 4, STEPS = 15 };
  citra_scene *alone[N], *batch[N];
  for (int i = 0; i < N; i++) {
    alone[i] = seeded_scene(model, map, 40 + i);
    batch[i] = seeded_scene(model, map, 40 + i);
  }
  citra_status statuses[N];
  for (int t = 0; t < STEPS; t++) {
    for (int i = 0; i < N; i++) EXPECT_STATUS(citra_scene_step(alone[i], NULL), CITRA_STATUS_OK);
    EXPECT_STATUS(citra_scene_step_many(batch, N, 2, statuses), CITRA_STATUS_OK);
    for (int i = 0; i < N; i++) EXPECT(statuses[i] == CITRA_STATUS_OK);
  }
  int same = 1;
  for (int i = 0; i < N; i++) {
    citra_agent_report ra[4], rb[4];
    for (int k = 0; k < 4; k++) ra[k].size = rb[k].size = sizeof ra[0];
    size_t na = 0, nb = 0;
    EXPECT_STATUS(citra_scene_get_agents(alone[i], ra, sizeof ra[0], 4, &na), CITRA_STATUS_OK);
    EXPECT_STATUS(citra_scene_get_agents(batch[i], rb, sizeof rb[0], 4, &nb), CITRA_STATUS_OK);
    same &= na == 4 && nb == 4;
    for (size_t k = 0; k < na && k < nb; k++) same &= memcmp(&ra[k].state, &rb[k].state, sizeof ra[k].state) == 0;
  }
  EXPECT(same);

  /* Refused whole: nothing steps, every entry gets the refusal's status. */
  citra_scene *twice[3] = {batch[0], batch[1], batch[0]};
  EXPECT_STATUS(citra_scene_step_many(twice, 3, 0, statuses), CITRA_STATUS_INVALID_ARGUMENT);
  EXPECT(strstr(citra_last_error_message(), "scenes[2] is scenes[0] again") != NULL);
  EXPECT(statuses[0] == CITRA_STATUS_INVALID_ARGUMENT && statuses[2] == CITRA_STATUS_INVALID_ARGUMENT);
  citra_scene *holes[2] = {batch[0], NULL};
  EXPECT_STATUS(citra_scene_step_many(holes, 2, 1, statuses), CITRA_STATUS_NULL_POINTER);
  EXPECT_STATUS(citra_scene_step_many(batch, N, 0, NULL), CITRA_STATUS_NULL_POINTER);
  EXPECT_STATUS(citra_scene_step_many(NULL, 0, 0, NULL), CITRA_STATUS_OK);
  uint64_t steps = 0;
  EXPECT_STATUS(citra_scene_counts(batch[0], &steps, NULL), CITRA_STATUS_OK);
  EXPECT(steps == STEPS);
  for (int i = 0; i < N; i++) {
    EXPECT_STATUS(citra_scene_free(alone[i]), CITRA_STATUS_OK);
    EXPECT_STATUS(citra_scene_free(batch[i]), CITRA_STATUS_OK);
  }
}

int main(int argc, char **argv) {
  if (argc < 2) {
    fprintf(stderr, "usage: test_api REPO_ROOT\n");
    return 2;
  }
  char path[4096];
  snprintf(path, sizeof path, "%s/onnx/models/fixture.onnx", argv[1]);

  /* Status names and NULL handling. */
  EXPECT(strcmp(citra_status_str(CITRA_STATUS_OK), "ok") == 0);
  EXPECT(strcmp(citra_status_str(12345), "unknown status") == 0);
  EXPECT_STATUS(citra_model_load_file(NULL, NULL), CITRA_STATUS_NULL_POINTER);
  EXPECT_STATUS(citra_scene_free(NULL), CITRA_STATUS_OK);
  EXPECT_STATUS(citra_map_free(NULL), CITRA_STATUS_OK);
  EXPECT_STATUS(citra_model_free(NULL), CITRA_STATUS_OK);

  citra_model *model = NULL;
  EXPECT_STATUS(citra_model_load_file("/no/such/model.onnx", &model), CITRA_STATUS_IO);
  EXPECT(model == NULL);
  EXPECT(strstr(citra_last_error_message(), "/no/such/model.onnx") != NULL);
  EXPECT_STATUS(citra_model_load_file(path, &model), CITRA_STATUS_OK);
  citra_model_info info = {.size = sizeof info};
  EXPECT_STATUS(citra_model_get_info(model, &info), CITRA_STATUS_OK);
  EXPECT(info.size == sizeof info);
  citra_model_info unsized_info = {.size = 0};
  EXPECT_STATUS(citra_model_get_info(model, &unsized_info), CITRA_STATUS_INVALID_ARGUMENT);

  /* ONNX Runtime options: defaults first (size set), then change what is needed. */
  citra_model_options mo = {.size = sizeof mo};
  EXPECT_STATUS(citra_model_options_default(&mo), CITRA_STATUS_OK);
  EXPECT(mo.intra_op_threads == 1 && mo.optimization_level == CITRA_OPTIMIZATION_LEVEL_ALL && !mo.parallel_execution);
  mo.intra_op_threads = 2;
  mo.allow_spinning = false;
  citra_model *threaded = NULL;
  EXPECT_STATUS(citra_model_load_file_with_options(path, &mo, &threaded), CITRA_STATUS_OK);
  citra_model_options back = {.size = sizeof back};
  EXPECT_STATUS(citra_model_get_options(threaded, &back), CITRA_STATUS_OK);
  EXPECT(back.intra_op_threads == 2 && !back.allow_spinning);
  EXPECT_STATUS(citra_model_free(threaded), CITRA_STATUS_OK);
  mo.optimization_level = 77;
  threaded = NULL;
  EXPECT_STATUS(citra_model_load_file_with_options(path, &mo, &threaded), CITRA_STATUS_INVALID_ARGUMENT);
  EXPECT(threaded == NULL);
  citra_model_options unsized_opts = {.size = 0};
  EXPECT_STATUS(citra_model_load_default_with_options(&unsized_opts, &threaded), CITRA_STATUS_INVALID_ARGUMENT);
  EXPECT(info.raster_channels == 9 && info.raster_width == 64);

  citra_map *bad = NULL;
  EXPECT_STATUS(citra_map_load_sumo("/no/such/net.xml", NULL, &bad), CITRA_STATUS_IO);
  EXPECT(bad == NULL);

  citra_map *map = road();
  size_t lights = 0;
  EXPECT_STATUS(citra_map_light_count(map, &lights), CITRA_STATUS_OK);
  EXPECT(lights == 1);
  char id_buf[8];
  EXPECT_STATUS(citra_map_light_id(map, 0, id_buf, sizeof id_buf, NULL), CITRA_STATUS_OK);
  EXPECT(strcmp(id_buf, "L") == 0);
  EXPECT_STATUS(citra_map_light_id(map, 1, id_buf, sizeof id_buf, NULL), CITRA_STATUS_INVALID_ARGUMENT);
  lanes(argv[1], map);
  geometry_lanes();
  gzipped(argv[1]);
  light_programs(argv[1]);
  host_actions(model, map, &info);
  step_many(model, map);

  citra_scene_config cfg = {.size = sizeof cfg};
  EXPECT_STATUS(citra_scene_config_default(&cfg), CITRA_STATUS_OK);
  EXPECT(cfg.seed == 0 && cfg.event_mask == 0xFFFFFFFFu);
  cfg.seed = 5;
  citra_scene *scene = NULL;
  EXPECT_STATUS(citra_scene_new(model, map, &cfg, &scene), CITRA_STATUS_OK);
  citra_scene_config unsized_cfg = {.size = 0};
  citra_scene *none = NULL;
  EXPECT_STATUS(citra_scene_new(model, map, &unsized_cfg, &none), CITRA_STATUS_INVALID_ARGUMENT);
  EXPECT(none == NULL);

  citra_agent_state s = {-60, -4, 0, 6};
  uint64_t a = 0, b = 0;
  EXPECT_STATUS(citra_scene_add_agent(scene, NULL, &s, CITRA_CONTROL_MODE_MODEL, &a), CITRA_STATUS_OK);
  citra_agent_state nan_state = {NAN, 0, 0, 0};
  EXPECT_STATUS(citra_scene_add_agent(scene, NULL, &nan_state, CITRA_CONTROL_MODE_MODEL, &b), CITRA_STATUS_INVALID_ARGUMENT);
  EXPECT(b == 0);
  citra_agent_state host = {-20, -4, 0, 0};
  EXPECT_STATUS(citra_scene_add_agent(scene, NULL, &host, CITRA_CONTROL_MODE_HOST, &b), CITRA_STATUS_OK);
  EXPECT_STATUS(citra_scene_set_target_speed(scene, a, INFINITY), CITRA_STATUS_INVALID_ARGUMENT);
  EXPECT_STATUS(citra_scene_set_target_speed(scene, 777, 3.0), CITRA_STATUS_NOT_FOUND);
  EXPECT_STATUS(citra_scene_set_target_speed(scene, a, 3.0), CITRA_STATUS_OK);
  citra_point wps[2] = {{-40, -4}, {-30, -2}};
  EXPECT_STATUS(citra_scene_set_waypoints(scene, a, wps, 2), CITRA_STATUS_OK);
  EXPECT_STATUS(citra_scene_set_light_state(scene, "L", CITRA_LIGHT_STATE_RED), CITRA_STATUS_OK);
  EXPECT_STATUS(citra_scene_set_light_state(scene, "nope", CITRA_LIGHT_STATE_RED), CITRA_STATUS_NOT_FOUND);

  /* Step events: what happened at each step, read once per step. */
  size_t n_events = 99;
  EXPECT_STATUS(citra_scene_events(scene, NULL, sizeof(citra_event), 0, &n_events), CITRA_STATUS_OK);
  EXPECT(n_events == 0); /* none before the first step */
  unsigned long long waypoint_events = 0, target_events = 0, event_step_ok = 1, wp_order_ok = 1;
  citra_step_timings timings = {.size = sizeof timings};
  for (int i = 0; i < 100; i++) {
    citra_agent_state moved = {-20 + 0.1 * i, -4, 0, 1.0};
    EXPECT_STATUS(citra_scene_set_agent_state(scene, b, &moved), CITRA_STATUS_OK);
    EXPECT_STATUS(citra_scene_step(scene, &timings), CITRA_STATUS_OK);
    citra_event ev[8];
    size_t n = 0;
    EXPECT_STATUS(citra_scene_events(scene, ev, sizeof ev[0], 8, &n), CITRA_STATUS_OK);
    for (size_t k = 0; k < n; k++) {
      event_step_ok &= ev[k].step == (uint64_t)(i + 1) && ev[k].size == sizeof ev[k];
      if (ev[k].agent == a && ev[k].kind == CITRA_EVENT_KIND_WAYPOINT_REACHED) {
        wp_order_ok &= ev[k].index == waypoint_events;
        waypoint_events++;
      }
      if (ev[k].agent == a && ev[k].kind == CITRA_EVENT_KIND_TARGET_SPEED_REACHED) target_events++;
    }
    if (n > 0) { /* the count query and a short buffer: BUFFER_TOO_SMALL with the count */
      size_t m = 0;
      EXPECT_STATUS(citra_scene_events(scene, NULL, sizeof ev[0], 0, &m), CITRA_STATUS_BUFFER_TOO_SMALL);
      EXPECT(m == n);
      EXPECT_STATUS(citra_scene_events(scene, ev, sizeof ev[0] - 8, 8, &m), CITRA_STATUS_INVALID_ARGUMENT);
    }
  }
  EXPECT(timings.size == sizeof timings && timings.model > 0);
  EXPECT(event_step_ok && wp_order_ok);
  EXPECT(waypoint_events == 2 && target_events >= 1);
  /* The last step's timings: wall clock and the thread's CPU time. */
  citra_step_profile prof = {.size = sizeof prof};
  EXPECT_STATUS(citra_scene_last_step_profile(scene, &prof), CITRA_STATUS_OK);
  EXPECT(prof.size == sizeof prof && prof.step == 100 && prof.model_agents == 1);
  EXPECT(prof.total > 0 && prof.total_cpu > 0 && prof.total_cpu <= prof.total + 2e-3);
  citra_step_profile unsized_prof = {.size = 0};
  EXPECT_STATUS(citra_scene_last_step_profile(scene, &unsized_prof), CITRA_STATUS_INVALID_ARGUMENT);
  citra_agent_report r = {.size = sizeof r};
  EXPECT_STATUS(citra_scene_get_agent(scene, a, &r), CITRA_STATUS_OK);
  EXPECT(r.size == sizeof r);
  if (r.waypoints_reached != 2) fprintf(stderr, "agent at (%.2f, %.2f) heading %.2f v %.2f reached %llu\n", r.state.x, r.state.y, r.state.heading, r.state.speed, (unsigned long long)r.waypoints_reached);
  EXPECT(r.waypoints_reached == 2);
  EXPECT(r.target_speed_ever_reached);
  EXPECT(fabs(r.state.speed - 3.0) <= 1.0);
  EXPECT_STATUS(citra_scene_get_agent(scene, 999, &r), CITRA_STATUS_NOT_FOUND);

  /* Recurrent state round trip. */
  float *h = calloc(info.recurrent_size, sizeof(float));
  EXPECT_STATUS(citra_scene_get_recurrent_state(scene, a, h, info.recurrent_size), CITRA_STATUS_OK);
  EXPECT_STATUS(citra_scene_set_recurrent_state(scene, a, h, info.recurrent_size), CITRA_STATUS_OK);
  h[0] = NAN;
  EXPECT_STATUS(citra_scene_set_recurrent_state(scene, a, h, info.recurrent_size), CITRA_STATUS_INVALID_ARGUMENT);
  free(h);

  /* Birdview and top-down pictures. */
  size_t len = 0;
  EXPECT_STATUS(citra_scene_birdview_len(scene, &len), CITRA_STATUS_OK);
  float *bv = malloc(len * sizeof(float));
  EXPECT_STATUS(citra_scene_render_birdview(scene, a, bv, len), CITRA_STATUS_OK);
  EXPECT_STATUS(citra_scene_render_birdview(scene, a, bv, len + 1), CITRA_STATUS_INVALID_ARGUMENT);
  free(bv);
  citra_view view = {0, 0, 0.5, 80, 40};
  unsigned char *rgba = malloc(80 * 4 * 40);
  EXPECT_STATUS(citra_scene_render_topdown(scene, &view, rgba, 80 * 4), CITRA_STATUS_OK);
  free(rgba);

  /* A view fitted to the whole map (400 x 16 m): the width sets the scale,
   * the margin stays background, the road is drawn in the middle. */
  citra_view fit = {0};
  EXPECT_STATUS(citra_map_fit_view(map, NULL, 200, 100, 4, &fit), CITRA_STATUS_OK);
  EXPECT(fit.center_x == 0 && fit.center_y == 0 && fit.meters_per_pixel == 400.0 / 192 && fit.width == 200 && fit.height == 100);
  citra_bounds part = {-10, -8, 10, 8};
  EXPECT_STATUS(citra_map_fit_view(map, &part, 200, 100, 0, &fit), CITRA_STATUS_OK);
  EXPECT(fit.meters_per_pixel == 16.0 / 100);
  citra_bounds dot = {1, 1, 1, 1};
  EXPECT_STATUS(citra_map_fit_view(map, &dot, 200, 100, 0, &fit), CITRA_STATUS_INVALID_ARGUMENT);
  EXPECT(fit.meters_per_pixel == 16.0 / 100);
  EXPECT_STATUS(citra_map_fit_view(map, NULL, 200, 100, 50, &fit), CITRA_STATUS_INVALID_ARGUMENT);
  EXPECT_STATUS(citra_map_fit_view(NULL, NULL, 200, 100, 0, &fit), CITRA_STATUS_NULL_POINTER);
  EXPECT_STATUS(citra_map_fit_view(map, NULL, 200, 100, 4, &fit), CITRA_STATUS_OK);
  rgba = malloc(200 * 4 * 100);
  EXPECT_STATUS(citra_scene_render_topdown(scene, &fit, rgba, 200 * 4), CITRA_STATUS_OK);
  EXPECT(rgba[0] == 34 && rgba[1] == 40 && rgba[2] == 34);                      /* margin: background */
  EXPECT(rgba[(50 * 200 + 100) * 4] != 34 || rgba[(50 * 200 + 100) * 4 + 1] != 40); /* centre: drawn */
  free(rgba);

  /* Last error copy with a small buffer. */
  char small[2];
  size_t need = 0;
  EXPECT_STATUS(citra_last_error(small, sizeof small, &need), CITRA_STATUS_BUFFER_TOO_SMALL);
  EXPECT(need > 0);

  EXPECT_STATUS(citra_scene_free(scene), CITRA_STATUS_OK);
  EXPECT_STATUS(citra_scene_free(scene), CITRA_STATUS_INVALID_HANDLE);
  EXPECT_STATUS(citra_map_free(map), CITRA_STATUS_OK);
  EXPECT_STATUS(citra_model_free(model), CITRA_STATUS_OK);
  EXPECT_STATUS(citra_model_free(model), CITRA_STATUS_INVALID_HANDLE);

  printf("%d passed, %d failed\n", checks - failures, failures);
  return failures == 0 ? 0 : 1;
}
