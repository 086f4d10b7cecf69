/*
 * tests/c/old_abi/citra.h: the PREVIOUS layout of control-itra's C API, as a
 * host compiled before step events saw it: the first sized layouts of
 * citra_agent_report (ending at red_light_violations) and
 * citra_scene_config (size and seed, no event_mask), no citra_event and no
 * citra_scene_events. Only what tests/c/old_abi/old_host.c uses is here.
 *
 * Hand-kept copy of the old declarations; python/tests/test_header.py
 * checks that every struct here is a prefix of the current one (same
 * fields, types and order) and every function has today's signature, so
 * the copy cannot drift from what the library was.
 */
#ifndef CITRA_H
#define CITRA_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

typedef enum {
  CITRA_STATUS_OK = 0,
  CITRA_STATUS_INVALID_ARGUMENT = 1,
  CITRA_STATUS_NULL_POINTER = 2,
  CITRA_STATUS_NOT_FOUND = 3,
  CITRA_STATUS_BUFFER_TOO_SMALL = 4,
  CITRA_STATUS_IO = 5,
  CITRA_STATUS_MAP_FORMAT = 6,
  CITRA_STATUS_MODEL_FORMAT = 7,
  CITRA_STATUS_MODEL_MISMATCH = 8,
  CITRA_STATUS_RUNTIME = 9,
  CITRA_STATUS_INFERENCE = 10,
  CITRA_STATUS_NON_FINITE_OUTPUT = 11,
  CITRA_STATUS_NO_MODEL = 12,
  CITRA_STATUS_BUSY = 13,
  CITRA_STATUS_INVALID_HANDLE = 14,
  CITRA_STATUS_PANIC = 15,
} citra_status;

typedef enum {
  CITRA_CONTROL_MODE_MODEL = 0,
  CITRA_CONTROL_MODE_HOST = 1,
  CITRA_CONTROL_MODE_HOST_ACTION = 2,
} citra_control_mode;

typedef struct citra_map citra_map;
typedef struct citra_model citra_model;
typedef struct citra_scene citra_scene;

typedef struct {
  size_t size;
  double length;
  double width;
  double rear_axle_offset;
} citra_agent_config;

typedef struct {
  double x;
  double y;
  double heading;
  double speed;
} citra_agent_state;

typedef struct {
  double x;
  double y;
} citra_point;

typedef struct {
  size_t size;
  bool left_handed;
  double origin_lat;
  double origin_lon;
} citra_map_options;

typedef struct {
  const citra_point *points;
  size_t len;
} citra_polygon;

typedef struct {
  const citra_point *points;
  size_t len;
  uint32_t kind;
} citra_polyline;

typedef struct {
  citra_point a;
  citra_point b;
  citra_point direction;
  const char *light_id;
} citra_stop_line;

typedef struct {
  size_t size;
  const citra_polygon *polygons;
  size_t polygon_count;
  const citra_point *triangles;
  size_t triangle_count;
  const citra_polyline *boundaries;
  size_t boundary_count;
  const citra_stop_line *stop_lines;
  size_t stop_line_count;
} citra_map_geometry;

typedef struct {
  size_t size;
  uint32_t raster_width;
  uint32_t raster_height;
  uint32_t raster_channels;
  double meters_per_pixel;
  double ego_col;
  double ego_row;
  size_t recurrent_size;
  size_t latent_size;
  double max_acceleration;
  double max_deceleration;
  double max_steering;
  double max_speed;
} citra_model_info;

/* The first layout: no collision_events, no off_road_events. */
typedef struct {
  size_t size;
  uint64_t id;
  citra_agent_state state;
  uint32_t mode;
  uint64_t waypoints_total;
  uint64_t waypoints_reached;
  bool has_target_speed;
  double target_speed;
  bool target_speed_reached;
  bool target_speed_ever_reached;
  bool collision;
  uint64_t collided_with;
  bool off_road;
  bool red_light;
  uint64_t collision_steps;
  uint64_t off_road_steps;
  uint64_t red_light_violations;
} citra_agent_report;

/* The first layout: no event_mask. */
typedef struct {
  size_t size;
  uint64_t seed;
} citra_scene_config;

typedef struct {
  size_t size;
  double render;
  double model;
  double kinematics_and_checks;
} citra_step_timings;

#ifdef __cplusplus
extern "C" {
#endif

citra_status citra_agent_config_default(citra_agent_config *out);
citra_status citra_scene_add_agent(citra_scene *scene, const citra_agent_config *config,
                                   const citra_agent_state *initial, uint32_t mode_value, uint64_t *out_id);
citra_status citra_scene_set_agent_state(citra_scene *scene, uint64_t id, const citra_agent_state *new_state);
citra_status citra_scene_set_waypoints(citra_scene *scene, uint64_t id, const citra_point *points, size_t count);
citra_status citra_map_options_default(citra_map_options *out);
citra_status citra_map_load_json(const char *path, const citra_map_options *opts, citra_map **out);
citra_status citra_map_from_geometry(const citra_map_geometry *geometry, const citra_map_options *opts,
                                     citra_map **out);
citra_status citra_map_free(citra_map *map);
citra_status citra_model_load_file(const char *path, citra_model **out);
citra_status citra_model_free(citra_model *model);
citra_status citra_model_get_info(const citra_model *model, citra_model_info *out);
citra_status citra_scene_get_agent(const citra_scene *scene, uint64_t id, citra_agent_report *out);
citra_status citra_scene_get_agents(const citra_scene *scene, citra_agent_report *out, size_t report_size,
                                    size_t capacity, size_t *out_len);
citra_status citra_scene_config_default(citra_scene_config *out);
citra_status citra_scene_new(const citra_model *model, const citra_map *map, const citra_scene_config *config,
                             citra_scene **out);
citra_status citra_scene_free(citra_scene *scene);
citra_status citra_scene_step(citra_scene *scene, citra_step_timings *timings);
citra_status citra_scene_counts(const citra_scene *scene, uint64_t *out_steps, size_t *out_agents);
const char *citra_status_str(uint32_t status);
const char *citra_last_error_message(void);

#ifdef __cplusplus
}
#endif

#endif /* CITRA_H */
