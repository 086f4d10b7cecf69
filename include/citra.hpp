// citra.hpp: a small header-only C++17 wrapper over the C API (citra.h).
//
// The C header stays the contract; this file only adds
//   - RAII handles (citra::Model, citra::Map, citra::Scene): move-only,
//     released by their destructors;
//   - exceptions: every failed call throws citra::Error, carrying the
//     citra_status and the library's message (citra_last_error_message);
//   - std::string / std::vector in place of (buffer, capacity) pairs;
//   - sized structs made ready (citra::sized<T>(), the _default functions):
//     every struct with a leading `size` gets it set to this build's sizeof;
//   - citra::sumo: conversions between SUMO's vehicle frame (front bumper,
//     navigational degrees) and control-itra's (box centre, radians
//     counter-clockwise from +x). Pure arithmetic, no SUMO dependency.
//
// Thread rules are those of citra.h: Model and Map may be shared (const) by
// any threads; a Scene is used by one thread at a time.
//
// Link exactly like the C API (-lcitra, or the CMake target citra::citra).
#ifndef CITRA_HPP
#define CITRA_HPP

#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "citra.h"

namespace citra {

/// A failed citra call: the status and the library's message.
class Error : public std::runtime_error {
 public:
  Error(citra_status status, const std::string& what) : std::runtime_error(what), status_(status) {}
  citra_status status() const noexcept { return status_; }

 private:
  citra_status status_;
};

/// Throws citra::Error unless `s` is CITRA_STATUS_OK. `call` names the call.
inline void check(citra_status s, const char* call) {
  if (s != CITRA_STATUS_OK) {
    throw Error(s, std::string(call) + ": " + citra_status_str(static_cast<uint32_t>(s)) + ": " +
                       citra_last_error_message());
  }
}

namespace detail {
// Reads a string through one of the (buf, capacity, &len) functions.
template <typename F>
std::string read_string(F&& f, const char* call) {
  std::string out(64, '\0');
  size_t len = 0;
  citra_status s = f(&out[0], out.size(), &len);
  if (s == CITRA_STATUS_BUFFER_TOO_SMALL) {
    out.assign(len + 1, '\0');
    s = f(&out[0], out.size(), &len);
  }
  check(s, call);
  out.resize(len);
  return out;
}

// Move-only owner of a C handle released by `Free`.
template <typename T, citra_status (*Free)(T*)>
class Handle {
 public:
  Handle() noexcept = default;
  explicit Handle(T* p) noexcept : p_(p) {}
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  Handle(Handle&& o) noexcept : p_(std::exchange(o.p_, nullptr)) {}
  Handle& operator=(Handle&& o) noexcept {
    if (this != &o) {
      reset();
      p_ = std::exchange(o.p_, nullptr);
    }
    return *this;
  }
  ~Handle() { reset(); }
  /// The C handle, still owned by this object (for calls the wrapper lacks).
  T* get() const noexcept { return p_; }
  explicit operator bool() const noexcept { return p_ != nullptr; }
  /// Gives up ownership: the caller frees the handle.
  T* release() noexcept { return std::exchange(p_, nullptr); }
  void reset() noexcept {
    if (p_) (void)Free(std::exchange(p_, nullptr));
  }

 private:
  T* p_ = nullptr;
};
}  // namespace detail

/// The loaded library's version ("MAJOR.MINOR.PATCH").
inline std::string version() { return citra_version(); }

/// Loads ONNX Runtime from `path` (empty: the default search, see citra.h).
/// A zeroed struct with its leading `size` set: what every sized struct
/// (citra_scene_config, citra_agent_report, citra_map_geometry, ...) needs
/// before a call.
template <typename T>
T sized() {
  T v{};
  v.size = sizeof(T);
  return v;
}

inline void runtime_init(const std::string& path = {}) {
  check(citra_runtime_init(path.empty() ? nullptr : path.c_str()), "citra_runtime_init");
}

/// A loaded model (immutable; share it between scenes and threads).
class Model : public detail::Handle<citra_model, citra_model_free> {
 public:
  using Handle::Handle;
  /// The model embedded in the library.
  static Model load_default() {
    citra_model* p = nullptr;
    check(citra_model_load_default(&p), "citra_model_load_default");
    return Model(p);
  }
  /// An ONNX file, checked against the model contract.
  static Model load_file(const std::string& path) {
    citra_model* p = nullptr;
    check(citra_model_load_file(path.c_str(), &p), "citra_model_load_file");
    return Model(p);
  }
  /// ONNX bytes (copied).
  static Model load_bytes(const std::vector<uint8_t>& bytes) {
    citra_model* p = nullptr;
    check(citra_model_load_bytes(bytes.data(), bytes.size(), &p), "citra_model_load_bytes");
    return Model(p);
  }
  citra_model_info info() const {
    citra_model_info i = sized<citra_model_info>();
    check(citra_model_get_info(get(), &i), "citra_model_get_info");
    return i;
  }
  std::string variant() const {
    return detail::read_string(
        [&](char* b, size_t c, size_t* n) { return citra_model_variant(get(), b, c, n); },
        "citra_model_variant");
  }
};

/// The map loaders' default options (size set), to change before a load.
inline citra_map_options default_map_options() {
  citra_map_options o = sized<citra_map_options>();
  check(citra_map_options_default(&o), "citra_map_options_default");
  return o;
}

/// A loaded map (immutable; share it between scenes and threads).
class Map : public detail::Handle<citra_map, citra_map_free> {
 public:
  using Handle::Handle;
  static Map load_sumo(const std::string& path, const citra_map_options* opts = nullptr) {
    citra_map* p = nullptr;
    check(citra_map_load_sumo(path.c_str(), opts, &p), "citra_map_load_sumo");
    return Map(p);
  }
  static Map load_lanelet2(const std::string& path, const citra_map_options* opts = nullptr) {
    citra_map* p = nullptr;
    check(citra_map_load_lanelet2(path.c_str(), opts, &p), "citra_map_load_lanelet2");
    return Map(p);
  }
  static Map load_json(const std::string& path, const citra_map_options* opts = nullptr) {
    citra_map* p = nullptr;
    check(citra_map_load_json(path.c_str(), opts, &p), "citra_map_load_json");
    return Map(p);
  }
  static Map from_geometry(const citra_map_geometry& g, const citra_map_options* opts = nullptr) {
    citra_map* p = nullptr;
    check(citra_map_from_geometry(&g, opts, &p), "citra_map_from_geometry");
    return Map(p);
  }
  citra_bounds bounds() const {
    citra_bounds b{};
    check(citra_map_bounds(get(), &b), "citra_map_bounds");
    return b;
  }
  size_t light_count() const {
    size_t n = 0;
    check(citra_map_light_count(get(), &n), "citra_map_light_count");
    return n;
  }
  std::string light_id(size_t index) const {
    return detail::read_string(
        [&](char* b, size_t c, size_t* n) { return citra_map_light_id(get(), index, b, c, n); },
        "citra_map_light_id");
  }
  /// All light ids, in light-index order (the order of Scene::set_lights).
  std::vector<std::string> light_ids() const {
    std::vector<std::string> ids;
    const size_t n = light_count();
    ids.reserve(n);
    for (size_t i = 0; i < n; i++) ids.push_back(light_id(i));
    return ids;
  }
  void save_json(const std::string& path) const {
    check(citra_map_save_json(get(), path.c_str()), "citra_map_save_json");
  }
};

/// The default car body (4.5 m x 1.9 m).
inline citra_agent_config default_agent_config() {
  citra_agent_config c = sized<citra_agent_config>();
  check(citra_agent_config_default(&c), "citra_agent_config_default");
  return c;
}

/// A scene: agents on a map, stepped by a model at its dt (10 Hz for the
/// shipped models; citra_scene_get_step_rules). One thread at a time.
class Scene : public detail::Handle<citra_scene, citra_scene_free> {
 public:
  using Handle::Handle;
  Scene(const Model& model, const Map& map, uint64_t seed = 0) : Scene(model, map, default_config(seed)) {}
  /// With every setting (citra::Scene::default_config, then change what you need).
  Scene(const Model& model, const Map& map, const citra_scene_config& cfg) {
    citra_scene* p = nullptr;
    check(citra_scene_new(model.get(), map.get(), &cfg, &p), "citra_scene_new");
    *this = Scene(p);
  }
  /// The default settings (every event kind recorded) with `seed`.
  static citra_scene_config default_config(uint64_t seed = 0) {
    citra_scene_config cfg = sized<citra_scene_config>();
    check(citra_scene_config_default(&cfg), "citra_scene_config_default");
    cfg.seed = seed;
    return cfg;
  }
  /// A scene without a model (host-driven agents only; rendering); `raster.size` set.
  static Scene render_only(const Map& map, const citra_raster_spec& raster, uint64_t seed = 0) {
    citra_scene_config cfg = default_config(seed);
    citra_scene* p = nullptr;
    check(citra_scene_new_render_only(map.get(), &raster, &cfg, &p), "citra_scene_new_render_only");
    return Scene(p);
  }

  uint64_t add_agent(const citra_agent_state& s, citra_control_mode mode = CITRA_CONTROL_MODE_MODEL,
                     const citra_agent_config* body = nullptr) {
    uint64_t id = 0;
    check(citra_scene_add_agent(get(), body, &s, static_cast<uint32_t>(mode), &id), "citra_scene_add_agent");
    return id;
  }
  void remove_agent(uint64_t id) { check(citra_scene_remove_agent(get(), id), "citra_scene_remove_agent"); }
  void set_state(uint64_t id, const citra_agent_state& s) {
    check(citra_scene_set_agent_state(get(), id, &s), "citra_scene_set_agent_state");
  }
  void set_states(const std::vector<uint64_t>& ids, const std::vector<citra_agent_state>& states) {
    if (ids.size() != states.size())
      throw Error(CITRA_STATUS_INVALID_ARGUMENT, "Scene::set_states: ids and states differ in length");
    check(citra_scene_set_agent_states(get(), ids.empty() ? nullptr : ids.data(),
                                       states.empty() ? nullptr : states.data(), ids.size()),
          "citra_scene_set_agent_states");
  }
  void set_control_mode(uint64_t id, citra_control_mode mode) {
    check(citra_scene_set_control_mode(get(), id, static_cast<uint32_t>(mode)), "citra_scene_set_control_mode");
  }
  /// A CITRA_CONTROL_MODE_HOST_ACTION agent's action for the next steps (held until set again).
  void set_action(uint64_t id, const citra_agent_action& a) {
    check(citra_scene_set_agent_action(get(), id, &a), "citra_scene_set_agent_action");
  }
  void set_actions(const std::vector<uint64_t>& ids, const std::vector<citra_agent_action>& actions) {
    if (ids.size() != actions.size())
      throw Error(CITRA_STATUS_INVALID_ARGUMENT, "Scene::set_actions: ids and actions differ in length");
    check(citra_scene_set_agent_actions(get(), ids.empty() ? nullptr : ids.data(),
                                        actions.empty() ? nullptr : actions.data(), ids.size()),
          "citra_scene_set_agent_actions");
  }
  /// The action the next step applies (clamped into the model's limits).
  citra_agent_action action(uint64_t id) const {
    citra_agent_action a{};
    check(citra_scene_get_agent_action(get(), id, &a), "citra_scene_get_agent_action");
    return a;
  }
  void set_waypoints(uint64_t id, const std::vector<citra_point>& pts) {
    check(citra_scene_set_waypoints(get(), id, pts.empty() ? nullptr : pts.data(), pts.size()),
          "citra_scene_set_waypoints");
  }
  void set_target_speed(uint64_t id, double v) {
    check(citra_scene_set_target_speed(get(), id, v), "citra_scene_set_target_speed");
  }
  void clear_target_speed(uint64_t id) {
    check(citra_scene_clear_target_speed(get(), id), "citra_scene_clear_target_speed");
  }
  /// Scale of the latent noise every model-driven agent draws (citra_scene_set_latent_scale: 1, the prior as
  /// trained; 0, its mean).
  void set_latent_scale(double scale) {
    check(citra_scene_set_latent_scale(get(), scale), "citra_scene_set_latent_scale");
  }
  double latent_scale() const {
    double s = 1.0;
    check(citra_scene_get_latent_scale(get(), &s), "citra_scene_get_latent_scale");
    return s;
  }
  void set_light(const std::string& light_id, citra_light_state s) {
    check(citra_scene_set_light_state(get(), light_id.c_str(), static_cast<uint32_t>(s)),
          "citra_scene_set_light_state");
  }
  /// Every light at once, in light-index order (Map::light_ids).
  void set_lights(const std::vector<uint32_t>& states) {
    check(citra_scene_set_light_states(get(), states.empty() ? nullptr : states.data(), states.size()),
          "citra_scene_set_light_states");
  }
  void run_light_programs(bool on) {
    check(citra_scene_run_light_programs(get(), on), "citra_scene_run_light_programs");
  }
  /// One step of dt (0.1 s by default); returns how long its parts took.
  citra_step_timings step() {
    citra_step_timings t = sized<citra_step_timings>();
    check(citra_scene_step(get(), &t), "citra_scene_step");
    return t;
  }
  uint64_t steps() const {
    uint64_t n = 0;
    check(citra_scene_counts(get(), &n, nullptr), "citra_scene_counts");
    return n;
  }
  size_t agent_count() const {
    size_t n = 0;
    check(citra_scene_counts(get(), nullptr, &n), "citra_scene_counts");
    return n;
  }
  citra_agent_report agent(uint64_t id) const {
    citra_agent_report r = sized<citra_agent_report>();
    check(citra_scene_get_agent(get(), id, &r), "citra_scene_get_agent");
    return r;
  }
  /// Reports of all agents, ascending ids. Reuses `out`'s storage.
  void agents(std::vector<citra_agent_report>& out) const {
    size_t n = 0;
    out.resize(out.capacity() > 0 ? out.capacity() : 16);
    citra_status s = citra_scene_get_agents(get(), out.data(), sizeof(citra_agent_report), out.size(), &n);
    if (s == CITRA_STATUS_BUFFER_TOO_SMALL) {
      out.resize(n);
      s = citra_scene_get_agents(get(), out.data(), sizeof(citra_agent_report), out.size(), &n);
    }
    check(s, "citra_scene_get_agents");
    out.resize(n);
  }
  std::vector<citra_agent_report> agents() const {
    std::vector<citra_agent_report> out;
    agents(out);
    return out;
  }
  /// What happened at the last step (collisions begun, off road, red
  /// lights, waypoints and target speeds reached), by agent id; replaced by
  /// each step. Reuses `out`'s storage.
  void events(std::vector<citra_event>& out) const {
    size_t n = 0;
    out.resize(out.capacity() > 0 ? out.capacity() : 16);
    citra_status s = citra_scene_events(get(), out.data(), sizeof(citra_event), out.size(), &n);
    if (s == CITRA_STATUS_BUFFER_TOO_SMALL) {
      out.resize(n);
      s = citra_scene_events(get(), out.data(), sizeof(citra_event), out.size(), &n);
    }
    check(s, "citra_scene_events");
    out.resize(n);
  }
  std::vector<citra_event> events() const {
    std::vector<citra_event> out;
    events(out);
    return out;
  }
  /// A top-down RGBA picture, rows of 4 * view.width bytes.
  std::vector<uint8_t> render_topdown(const citra_view& view) const {
    std::vector<uint8_t> rgba(size_t(view.width) * view.height * 4);
    check(citra_scene_render_topdown(get(), &view, rgba.data(), size_t(view.width) * 4),
          "citra_scene_render_topdown");
    return rgba;
  }
  void write_png(const citra_view& view, const std::string& path) const {
    check(citra_scene_write_png(get(), &view, path.c_str()), "citra_scene_write_png");
  }
};

/// SUMO's vehicle frame <-> control-itra's. SUMO (TraCI, libsumo, FCD)
/// places a vehicle by the centre of its FRONT bumper and gives its angle in
/// navigational degrees (0 = north, clockwise); control-itra uses the box
/// centre and radians counter-clockwise from +x (east). Both use SUMO's
/// network coordinates (x east, y north), so only these change.
namespace sumo {

constexpr double kPi = 3.14159265358979323846;

/// Navigational degrees (clockwise from north) -> radians CCW from east, in (-pi, pi].
inline double heading_from_angle(double angle_deg) {
  double h = kPi / 2 - angle_deg * kPi / 180.0;
  h = std::remainder(h, 2 * kPi);  // [-pi, pi]
  return h <= -kPi ? h + 2 * kPi : h;
}

/// Radians CCW from east -> navigational degrees, in [0, 360).
inline double angle_from_heading(double heading) {
  double a = std::fmod(90.0 - heading * 180.0 / kPi, 360.0);
  if (a < 0) a += 360.0;
  return a >= 360.0 ? 0.0 : a;
}

/// A SUMO placement: front-bumper position and navigational angle.
struct FrontPose {
  double x;      ///< front bumper, metres east
  double y;      ///< front bumper, metres north
  double angle;  ///< degrees clockwise from north
};

/// SUMO front bumper + angle + speed -> control-itra state (box centre) for
/// a vehicle `length` metres long.
inline citra_agent_state state_from_sumo(double front_x, double front_y, double angle_deg, double speed,
                                         double length) {
  const double a = angle_deg * kPi / 180.0;
  citra_agent_state s{};
  s.x = front_x - 0.5 * length * std::sin(a);
  s.y = front_y - 0.5 * length * std::cos(a);
  s.heading = heading_from_angle(angle_deg);
  s.speed = speed < 0 ? 0 : speed;
  return s;
}

/// control-itra state -> SUMO front bumper + angle (for Vehicle::moveToXY).
inline FrontPose front_from_state(const citra_agent_state& s, double length) {
  FrontPose p{};
  p.x = s.x + 0.5 * length * std::cos(s.heading);
  p.y = s.y + 0.5 * length * std::sin(s.heading);
  p.angle = angle_from_heading(s.heading);
  return p;
}

/// SUMO's signal character (TrafficLight::getRedYellowGreenState, one per
/// link index) -> citra_light_state: r/s red, y/u yellow, G/g green, o/O off.
/// Unknown characters map to red (the safe reading).
inline citra_light_state light_from_char(char c) {
  switch (c) {
    case 'G':
    case 'g':
      return CITRA_LIGHT_STATE_GREEN;
    case 'y':
    case 'u':
      return CITRA_LIGHT_STATE_YELLOW;
    case 'o':
    case 'O':
      return CITRA_LIGHT_STATE_OFF;
    default:
      return CITRA_LIGHT_STATE_RED;
  }
}

}  // namespace sumo
}  // namespace citra

#endif  // CITRA_HPP
