/*
 * game_loop.c: control-itra inside a game engine's frame loop.
 *
 * The model steps at a fixed 10 Hz (dt = 0.1 s); the render loop runs
 * faster (60 FPS here) and draws poses interpolated between the last two
 * model states, so motion is smooth at any frame rate. The example writes
 * the frames as PNGs (`ffmpeg -framerate 60 -i frame_%05d.png out.mp4` makes
 * a video of them).
 *
 * Two ways to run the model:
 *   default     the classic fixed-step loop on one thread: an accumulator
 *               collects frame time and runs as many 0.1 s steps as fit
 *               (Glenn Fiedler's "Fix your timestep").
 *   --threaded  the steps run on a worker thread that owns the simulation
 *               scene; the render thread never calls into it. The renderer
 *               draws between step k-1 and k while the worker computes k+1,
 *               so a step may take up to 0.1 s without dropping a frame.
 *               The two threads only share plain snapshots (arrays of agent
 *               states) under a mutex.
 *
 * Rendering: a second, render-only scene on the same map holds host-driven
 * copies of the agents at their interpolated poses; citra_scene_write_png
 * draws it (a real engine draws its own meshes at those poses instead).
 * Frame time is a fixed 1/FPS of simulated time (a real engine uses its
 * measured frame time), so every run writes the same frames.
 *
 * Traffic: cars enter a four-way junction from all four arms, go straight or
 * turn, and are replaced by new cars when they reach their exit; the host
 * cycles the lights. The embedded default model, until a trained one lands,
 * is the fixture: it keeps its target speed, steers to its waypoints and
 * ignores lights and other cars, so expect collisions in the junction.
 *
 *   usage: game_loop [--out DIR] [--seconds S] [--fps F] [--cars N] [--every K] [--threaded]
 */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "citra.h"

#define DT 0.1
#define MAX_CARS 32
#define LANE 3.5   /* lane centre offset from the road axis */
#define ARM 95.0   /* where cars enter and leave */
static const double PI = 3.14159265358979323846;

#define CHECK(call)                                                                            \
  do {                                                                                         \
    citra_status s_ = (call);                                                                  \
    if (s_ != CITRA_STATUS_OK) {                                                               \
      fprintf(stderr, "%s failed: %s: %s\n", #call, citra_status_str(s_), citra_last_error_message()); \
      exit(1);                                                                                 \
    }                                                                                          \
  } while (0)

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* ---- snapshots: what the simulation hands to the renderer ---------------- */

typedef struct {
  uint64_t id; /* simulation agent id (never reused) */
  citra_agent_state state;
} car_pose;

typedef struct {
  long step; /* the model step this is the state after */
  size_t n;
  car_pose cars[MAX_CARS];
  uint32_t lights[4]; /* citra_light_state of "west", "east", "south", "north" */
  uint64_t collisions; /* collision events so far */
} snapshot;

static const char *LIGHT_IDS[4] = {"west", "east", "south", "north"};

/* ---- the simulation (owns the model scene) ------------------------------- */

typedef struct {
  citra_scene *scene;
  uint64_t ids[MAX_CARS];
  size_t n;
  long step;
  unsigned spawn_counter;
  uint64_t collisions; /* pairs of cars whose boxes began to overlap */
  int target_cars;
  double step_time_total, step_time_max;
} sim;

/* Travel direction of each arm's inbound lane: from the west going east, etc. */
static const double ARM_DIR[4][2] = {{1, 0}, {-1, 0}, {0, 1}, {0, -1}};

/* Right-hand traffic: a lane for direction d lies LANE metres to its right. */
static citra_point lane_point(const double d[2], double along) {
  citra_point p = {along * d[0] + LANE * d[1], along * d[1] - LANE * d[0]};
  return p;
}

/* A car entering from arm `a` with turn 0 straight, 1 right, 2 left. */
static void route(int a, int turn, citra_agent_state *start, citra_point *wps, size_t *n) {
  const double *d = ARM_DIR[a];
  double e[2];
  if (turn == 0) e[0] = d[0], e[1] = d[1];
  else if (turn == 1) e[0] = d[1], e[1] = -d[0]; /* right of d */
  else e[0] = -d[1], e[1] = d[0];                /* left of d */
  citra_point p0 = lane_point(d, -ARM);
  start->x = p0.x;
  start->y = p0.y;
  start->heading = atan2(d[1], d[0]);
  start->speed = 8;
  size_t k = 0;
  wps[k++] = lane_point(d, -40);
  wps[k++] = lane_point(d, -12);
  if (turn != 0) {
    /* A quadratic Bezier from the entry lane to the exit lane through the
     * corner where the two lane lines cross. */
    citra_point a0 = lane_point(d, -12), a2 = lane_point(e, 10);
    /* corner c: c.r_d = LANE (entry lane), c.r_e = LANE (exit lane), r = right normal */
    double rd[2] = {d[1], -d[0]}, re[2] = {e[1], -e[0]};
    double det = rd[0] * re[1] - rd[1] * re[0];
    citra_point c = {LANE * (re[1] - rd[1]) / det, LANE * (rd[0] - re[0]) / det};
    for (int i = 1; i <= 3; i++) {
      double t = i / 4.0, u = 1 - t;
      citra_point q = {u * u * a0.x + 2 * u * t * c.x + t * t * a2.x, u * u * a0.y + 2 * u * t * c.y + t * t * a2.y};
      wps[k++] = q;
    }
  }
  wps[k++] = lane_point(e, 12);
  wps[k++] = lane_point(e, 50);
  wps[k++] = lane_point(e, ARM - 5);
  *n = k;
}

/* Is the entry of arm `a` free of cars (nothing within 15 m)? */
static bool entry_free(const sim *s, int a) {
  citra_point p = lane_point(ARM_DIR[a], -ARM);
  for (size_t i = 0; i < s->n; i++) {
    citra_agent_report r = {.size = sizeof r};
    CHECK(citra_scene_get_agent(s->scene, s->ids[i], &r));
    if (hypot(r.state.x - p.x, r.state.y - p.y) < 15) return false;
  }
  return true;
}

static void spawn(sim *s) {
  for (int tries = 0; tries < 4 && (int)s->n < s->target_cars; tries++) {
    unsigned c = s->spawn_counter++;
    int a = (int)(c % 4), turn = (int)((c / 4 + c) % 3);
    if (!entry_free(s, a)) continue;
    citra_agent_state st;
    citra_point wps[16];
    size_t nw = 0;
    route(a, turn, &st, wps, &nw);
    uint64_t id;
    CHECK(citra_scene_add_agent(s->scene, NULL, &st, CITRA_CONTROL_MODE_MODEL, &id));
    CHECK(citra_scene_set_waypoints(s->scene, id, wps, nw));
    CHECK(citra_scene_set_target_speed(s->scene, id, turn == 0 ? 9.0 : 6.5));
    s->ids[s->n++] = id;
  }
}

/* Host light cycle: east-west green 8 s, yellow 2 s, then north-south. */
static void set_lights(sim *s, uint32_t out[4]) {
  double t = fmod(s->step * DT, 20.0);
  uint32_t ew = t < 8 ? CITRA_LIGHT_STATE_GREEN : t < 10 ? CITRA_LIGHT_STATE_YELLOW : CITRA_LIGHT_STATE_RED;
  uint32_t ns = t < 10 ? CITRA_LIGHT_STATE_RED : t < 18 ? CITRA_LIGHT_STATE_GREEN : CITRA_LIGHT_STATE_YELLOW;
  out[0] = out[1] = ew;
  out[2] = out[3] = ns;
  for (int i = 0; i < 4; i++) CHECK(citra_scene_set_light_state(s->scene, LIGHT_IDS[i], out[i]));
}

/* One fixed step: host logic, the model, then a snapshot for the renderer. */
static void sim_step(sim *s, snapshot *out) {
  uint32_t lights[4];
  set_lights(s, lights);
  double t0 = now_s();
  CHECK(citra_scene_step(s->scene, NULL));
  double el = now_s() - t0;
  s->step_time_total += el;
  if (el > s->step_time_max) s->step_time_max = el;
  s->step++;
  /* Collisions from the step's events: each pair once, as it begins (both
   * cars get an event; count the one of the lower id). Cars that passed
   * their last waypoint leave. */
  citra_event ev[MAX_CARS * (MAX_CARS + 16)]; /* every pair, every waypoint of a route: never short */
  size_t ne = 0;
  CHECK(citra_scene_events(s->scene, ev, sizeof ev[0], sizeof ev / sizeof ev[0], &ne));
  for (size_t k = 0; k < ne; k++)
    if (ev[k].kind == CITRA_EVENT_KIND_COLLISION && ev[k].agent < ev[k].other_agent) s->collisions++;
  size_t w = 0;
  for (size_t i = 0; i < s->n; i++) {
    citra_agent_report r = {.size = sizeof r};
    CHECK(citra_scene_get_agent(s->scene, s->ids[i], &r));
    if (r.waypoints_reached >= r.waypoints_total) {
      CHECK(citra_scene_remove_agent(s->scene, s->ids[i]));
      continue;
    }
    s->ids[w++] = s->ids[i];
  }
  s->n = w;
  if (s->step % 10 == 0) spawn(s);
  out->step = s->step;
  out->n = s->n;
  for (size_t i = 0; i < s->n; i++) {
    citra_agent_report r = {.size = sizeof r};
    CHECK(citra_scene_get_agent(s->scene, s->ids[i], &r));
    out->cars[i].id = r.id;
    out->cars[i].state = r.state;
  }
  memcpy(out->lights, lights, sizeof lights);
  out->collisions = s->collisions;
}

/* ---- the renderer (owns the render-only scene) --------------------------- */

typedef struct {
  citra_scene *scene;
  uint64_t sim_ids[MAX_CARS], ids[MAX_CARS]; /* sim agent -> render agent */
  size_t n;
  citra_view view;
  const char *dir;
  long frames_written;
  double render_time;
} renderer;

static double lerp_angle(double a, double b, double t) {
  double d = remainder(b - a, 2 * PI);
  return a + t * d;
}

/* Draws `prev` -> `next` at fraction `alpha` in [0, 1]. */
static void render_frame(renderer *r, const snapshot *prev, const snapshot *next, double alpha, long frame,
                         bool write) {
  double t0 = now_s();
  /* Drop render agents whose car is gone. */
  size_t w = 0;
  for (size_t i = 0; i < r->n; i++) {
    bool alive = false;
    for (size_t j = 0; j < next->n; j++) alive |= next->cars[j].id == r->sim_ids[i];
    if (!alive) {
      CHECK(citra_scene_remove_agent(r->scene, r->ids[i]));
      continue;
    }
    r->sim_ids[w] = r->sim_ids[i];
    r->ids[w++] = r->ids[i];
  }
  r->n = w;
  for (size_t j = 0; j < next->n; j++) {
    const car_pose *b = &next->cars[j];
    citra_agent_state s = b->state;
    for (size_t i = 0; i < prev->n; i++) {
      const car_pose *a = &prev->cars[i];
      if (a->id != b->id) continue;
      /* Interpolate unless it jumped (a teleport): then show the new pose. */
      if (hypot(b->state.x - a->state.x, b->state.y - a->state.y) < 10) {
        s.x = a->state.x + alpha * (b->state.x - a->state.x);
        s.y = a->state.y + alpha * (b->state.y - a->state.y);
        s.heading = lerp_angle(a->state.heading, b->state.heading, alpha);
        s.speed = a->state.speed + alpha * (b->state.speed - a->state.speed);
      }
    }
    size_t k = 0;
    while (k < r->n && r->sim_ids[k] != b->id) k++;
    if (k == r->n) {
      CHECK(citra_scene_add_agent(r->scene, NULL, &s, CITRA_CONTROL_MODE_HOST, &r->ids[k]));
      r->sim_ids[k] = b->id;
      r->n++;
    } else {
      CHECK(citra_scene_set_agent_state(r->scene, r->ids[k], &s));
    }
  }
  for (int i = 0; i < 4; i++) CHECK(citra_scene_set_light_state(r->scene, LIGHT_IDS[i], next->lights[i]));
  if (write) {
    char path[4096];
    snprintf(path, sizeof path, "%s/frame_%05ld.png", r->dir, frame);
    CHECK(citra_scene_write_png(r->scene, &r->view, path));
    r->frames_written++;
  }
  r->render_time += now_s() - t0;
}

/* ---- the threaded variant: a worker owns the simulation ------------------ */

typedef struct {
  pthread_mutex_t mu;
  pthread_cond_t cv;
  sim *sim;
  snapshot ring[3]; /* steps k-1, k (being drawn) and k+1 (being computed) */
  long latest;      /* the newest finished step */
  long wanted;      /* the worker may compute steps up to this one */
  bool quit;
  double render_waits; /* seconds the renderer waited for a step */
} shared;

static void *worker(void *arg) {
  shared *sh = arg;
  snapshot tmp;
  pthread_mutex_lock(&sh->mu);
  for (;;) {
    while (!sh->quit && sh->latest >= sh->wanted) pthread_cond_wait(&sh->cv, &sh->mu);
    if (sh->quit) break;
    pthread_mutex_unlock(&sh->mu);
    sim_step(sh->sim, &tmp); /* only this thread touches the simulation scene */
    pthread_mutex_lock(&sh->mu);
    sh->ring[tmp.step % 3] = tmp;
    sh->latest = tmp.step;
    pthread_cond_broadcast(&sh->cv);
  }
  pthread_mutex_unlock(&sh->mu);
  return NULL;
}

static int mkdirs(const char *dir) {
  char buf[4096];
  snprintf(buf, sizeof buf, "%s", dir);
  for (char *p = buf + 1; *p; p++) {
    if (*p != '/') continue;
    *p = 0;
    if (mkdir(buf, 0755) != 0 && errno != EEXIST) return -1;
    *p = '/';
  }
  return mkdir(buf, 0755) != 0 && errno != EEXIST ? -1 : 0;
}

static citra_map *make_junction(void) {
  citra_point ew[4] = {{-100, -7}, {100, -7}, {100, 7}, {-100, 7}};
  citra_point ns[4] = {{-7, -100}, {7, -100}, {7, 100}, {-7, 100}};
  citra_polygon polys[2] = {{ew, 4}, {ns, 4}};
  citra_point l1[2] = {{-100, 0}, {-7, 0}}, l2[2] = {{7, 0}, {100, 0}};
  citra_point l3[2] = {{0, -100}, {0, -7}}, l4[2] = {{0, 7}, {0, 100}};
  citra_polyline lines[4] = {{l1, 2, CITRA_BOUNDARY_KIND_SOLID}, {l2, 2, CITRA_BOUNDARY_KIND_SOLID},
                             {l3, 2, CITRA_BOUNDARY_KIND_SOLID}, {l4, 2, CITRA_BOUNDARY_KIND_SOLID}};
  citra_stop_line stops[4] = {
      {{-8, -7}, {-8, 0}, {1, 0}, "west"},   {{8, 0}, {8, 7}, {-1, 0}, "east"},
      {{0, -8}, {7, -8}, {0, 1}, "south"},  {{-7, 8}, {0, 8}, {0, -1}, "north"},
  };
  citra_map_geometry g = {.size = sizeof g, .polygons = polys, .polygon_count = 2, .boundaries = lines,
                          .boundary_count = 4, .stop_lines = stops, .stop_line_count = 4};
  citra_map *map = NULL;
  CHECK(citra_map_from_geometry(&g, NULL, &map));
  return map;
}

int main(int argc, char **argv) {
  const char *dir = "build/game_loop";
  double seconds = 3, fps = 60;
  int cars = 8, every = 1;
  bool threaded = false;
  for (int i = 1; i < argc; i++) {
    if (!strcmp(argv[i], "--out") && i + 1 < argc) dir = argv[++i];
    else if (!strcmp(argv[i], "--seconds") && i + 1 < argc) seconds = atof(argv[++i]);
    else if (!strcmp(argv[i], "--fps") && i + 1 < argc) fps = atof(argv[++i]);
    else if (!strcmp(argv[i], "--cars") && i + 1 < argc) cars = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--every") && i + 1 < argc) every = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--threaded")) threaded = true;
    else {
      fprintf(stderr, "usage: game_loop [--out DIR] [--seconds S] [--fps F] [--cars N] [--every K] [--threaded]\n");
      return 2;
    }
  }
  if (!(seconds > 0) || !(fps >= 10) || cars < 1 || cars > MAX_CARS || every < 1) {
    fprintf(stderr, "game_loop: bad arguments\n");
    return 2;
  }
  if (mkdirs(dir) != 0) {
    fprintf(stderr, "game_loop: cannot create %s\n", dir);
    return 1;
  }

  citra_model *model = NULL;
  CHECK(citra_model_load_default(&model));
  citra_map *map = make_junction();
  citra_scene_config cfg = {.size = sizeof cfg};
  CHECK(citra_scene_config_default(&cfg));
  cfg.seed = 7;
  sim s = {0};
  s.target_cars = cars;
  CHECK(citra_scene_new(model, map, &cfg, &s.scene));
  /* The renderer's scene: same map, no model, host-driven copies only. */
  citra_raster_spec raster = {sizeof raster, 64, 64, 0.5, 32, 44, "drivable_area"};
  renderer r = {0};
  r.dir = dir;
  r.view = (citra_view){.center_x = 0, .center_y = 0, .meters_per_pixel = 0.5, .width = 400, .height = 400};
  CHECK(citra_scene_new_render_only(map, &raster, &cfg, &r.scene));
  CHECK(citra_model_free(model));
  CHECK(citra_map_free(map));

  /* Warm-up: a few steps' worth of cars before the first frame. */
  spawn(&s);
  snapshot prev, next;
  sim_step(&s, &prev);
  next = prev;

  const double frame_dt = 1.0 / fps;
  const long frames = (long)(seconds * fps + 0.5);
  double t_start = now_s();
  shared sh;
  pthread_t th;

  if (!threaded) {
    /* Fixed-timestep loop: accumulate frame time, step while a step fits,
     * draw the blend of the last two states. */
    double acc = 0;
    sim_step(&s, &next);
    for (long f = 0; f < frames; f++) {
      acc += frame_dt;
      while (acc >= DT) {
        prev = next;
        sim_step(&s, &next);
        acc -= DT;
      }
      render_frame(&r, &prev, &next, acc / DT, f, f % every == 0);
    }
  } else {
    /* Worker thread: the render thread shows time t between steps k-1 and k
     * (k = floor(t / DT) + 1 counted from the warm-up step), and lets the
     * worker run one step ahead. */
    memset(&sh, 0, sizeof sh);
    pthread_mutex_init(&sh.mu, NULL);
    pthread_cond_init(&sh.cv, NULL);
    sh.sim = &s;
    sh.ring[prev.step % 3] = prev;
    sh.latest = prev.step;
    sh.wanted = prev.step + 1;
    const long base = prev.step;
    if (pthread_create(&th, NULL, worker, &sh) != 0) {
      fprintf(stderr, "game_loop: pthread_create failed\n");
      return 1;
    }
    for (long f = 0; f < frames; f++) {
      double t = f * frame_dt;
      long k = base + (long)floor(t / DT + 1e-9) + 1;
      double alpha = (t - (k - 1 - base) * DT) / DT;
      pthread_mutex_lock(&sh.mu);
      if (sh.wanted < k + 1) {
        sh.wanted = k + 1;
        pthread_cond_broadcast(&sh.cv);
      }
      double w0 = now_s();
      while (sh.latest < k) pthread_cond_wait(&sh.cv, &sh.mu);
      sh.render_waits += now_s() - w0;
      prev = sh.ring[(k - 1) % 3];
      next = sh.ring[k % 3];
      pthread_mutex_unlock(&sh.mu);
      render_frame(&r, &prev, &next, alpha, f, f % every == 0);
    }
    pthread_mutex_lock(&sh.mu);
    sh.quit = true;
    pthread_cond_broadcast(&sh.cv);
    pthread_mutex_unlock(&sh.mu);
    pthread_join(th, NULL);
  }
  double wall = now_s() - t_start;

  printf("game_loop (%s): %ld frames at %.0f FPS over %.1f s of traffic, %ld model steps at 10 Hz\n",
         threaded ? "model on a worker thread" : "single thread, fixed-step accumulator", frames, fps, seconds,
         s.step);
  printf("  model step: mean %.2f ms, max %.2f ms (budget %.0f ms per step)\n",
         s.step ? 1e3 * s.step_time_total / s.step : 0.0, 1e3 * s.step_time_max, 1e3 * DT);
  printf("  render (interpolate + PNG): mean %.2f ms per frame; %ld PNGs in %s/\n",
         frames ? 1e3 * r.render_time / frames : 0.0, r.frames_written, dir);
  if (threaded) printf("  render thread waited %.3f s in all for steps\n", sh.render_waits);
  printf("  cars on the road at the end %zu, collision events %llu (the fixture model ignores other cars)\n", s.n,
         (unsigned long long)s.collisions);
  printf("  wall time %.2f s\n", wall);
  CHECK(citra_scene_free(r.scene));
  CHECK(citra_scene_free(s.scene));
  return 0;
}
