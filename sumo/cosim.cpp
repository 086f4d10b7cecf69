// sumo/cosim.cpp: citra::sumo::CoSim (include/citra_sumo.hpp) over libsumo,
// or over libtraci when compiled with -DCITRA_SUMO_LIBTRACI (the two APIs
// are the same C++ functions in namespaces `libsumo` and `libtraci`).
// The choices made where SUMO and the model differ are in docs/sumo.md.
#ifdef CITRA_SUMO_LIBTRACI
#include <libsumo/libtraci.h>
namespace S = libtraci;
#else
#include <libsumo/libsumo.h>
namespace S = libsumo;
#endif

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <regex>
#include <set>
#include <stdexcept>
#include <unordered_map>
#include <unordered_set>

#include "citra_sumo.hpp"
#include "route.hpp"

namespace citra {
namespace sumo {

const char* backend() {
#ifdef CITRA_SUMO_LIBTRACI
  return "libtraci";
#else
  return "libsumo";
#endif
}

void start(const std::vector<std::string>& args, const std::string& sumo_binary) {
#ifdef CITRA_SUMO_LIBTRACI
  std::string bin = sumo_binary;
  if (bin.empty()) {
    const char* home = std::getenv("SUMO_HOME");
    bin = home && *home ? std::string(home) + "/bin/sumo" : "sumo";
  } else if (bin.find('/') == std::string::npos) {
    const char* home = std::getenv("SUMO_HOME");
    if (home && *home) bin = std::string(home) + "/bin/" + bin;
  }
  std::vector<std::string> cmd{bin};
  cmd.insert(cmd.end(), args.begin(), args.end());
  S::Simulation::start(cmd);
#else
  if (!sumo_binary.empty() && sumo_binary != "sumo")
    throw std::runtime_error("citra_sumo over libsumo runs SUMO in-process: '" + sumo_binary +
                             "' needs libcitra_sumo_traci (libtraci)");
  S::Simulation::load(args);
#endif
}

void connect(int port, const std::string& host, int order) {
#ifdef CITRA_SUMO_LIBTRACI
  S::Simulation::init(port, libsumo::DEFAULT_NUM_RETRIES, host);
  if (order != 0) S::Simulation::setOrder(order);
#else
  (void)port, (void)host, (void)order;
  throw std::runtime_error("citra_sumo over libsumo cannot attach to a TraCI server: link libcitra_sumo_traci");
#endif
}

void screenshot(const std::string& file, const std::string& view) {
#ifdef CITRA_SUMO_LIBTRACI
  S::GUI::screenshot(view, file);
#else
  (void)file, (void)view;
  throw std::runtime_error("citra_sumo over libsumo has no sumo-gui: link libcitra_sumo_traci and start \"sumo-gui\"");
#endif
}

void close() { S::Simulation::close(); }
double time() { return S::Simulation::getTime(); }
int min_expected_vehicles() { return S::Simulation::getMinExpectedNumber(); }

const char* to_string(HandBack r) {
  switch (r) {
    case HandBack::requested: return "requested";
    case HandBack::off_road: return "off_road";
    case HandBack::unplaceable: return "unplaceable";
    case HandBack::stop: return "stop";
    case HandBack::route_end: return "route_end";
  }
  return "unknown";
}

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// FNV-1a plus a finaliser: the same on every platform and run.
uint64_t stable_hash(const std::string& s, uint64_t seed) {
  uint64_t h = 1469598103934665603ull ^ (seed * 0x9E3779B97F4A7C15ull);
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
  h ^= h >> 33;
  h *= 0xff51afd7ed558ccdull;
  h ^= h >> 33;
  return h;
}

// "true"/"1"/"yes" -> 1, "false"/"0"/"no" -> 0, anything else (unset) -> -1.
int tristate(std::string v) {
  std::transform(v.begin(), v.end(), v.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  if (v == "1" || v == "true" || v == "yes" || v == "on") return 1;
  if (v == "0" || v == "false" || v == "no" || v == "off") return 0;
  return -1;
}

std::string dirname_of(const std::string& p) {
  const size_t s = p.rfind('/');
  return s == std::string::npos ? "" : p.substr(0, s + 1);
}

// The net control-itra loads: Options::net_file, else SUMO's net-file
// option (relative to the .sumocfg's folder, as SUMO reads it).
std::string net_path(const Options& o) {
  if (!o.net_file.empty()) return o.net_file;
  std::string net = S::Simulation::getOption("net-file");
  if (net.empty()) throw std::runtime_error("citra_sumo: SUMO has no net-file option; set Options::net_file");
  // SUMO reports the path it opened; older versions gave it as written in
  // the .sumocfg (relative to the .sumocfg's folder).
  if (net[0] != '/' && !std::ifstream(net).good()) {
    const std::string cfg = S::Simulation::getOption("configuration-file");
    if (!cfg.empty()) net = dirname_of(cfg) + net;
  }
  return net;
}

citra_light_state light_state(char c, MinorGreen mg) {
  if (c == 'g') {
    switch (mg) {
      case MinorGreen::green: return CITRA_LIGHT_STATE_GREEN;
      case MinorGreen::yellow: return CITRA_LIGHT_STATE_YELLOW;
      case MinorGreen::red: return CITRA_LIGHT_STATE_RED;
    }
  }
  return citra::sumo::light_from_char(c);
}

struct Car {
  uint64_t agent = 0;
  bool driven = false;
  bool ever_driven = false;
  double length = 5;
  // While driven:
  std::vector<RoutePoint> wps;  // the planned path, to the route's end or the next stop
  std::vector<std::string> plan_edges;  // the edges wps runs along
  long off_plan_run = 0;                // SUMO steps in a row on an edge not in plan_edges, heading along it
  bool ends_at_stop = false;
  double tau = 1, decel = 4.5;   // SUMO's headway time and deceleration for the car: its brake gap
  std::string stop_key;          // the next stop when planned ("" none): a new one re-plans
  size_t wp_base = 0;            // index in wps of the scene's waypoint 0
  size_t wp_shown = SIZE_MAX;    // wps index whose lane speed is the target now
  double max_speed = 0, speed_factor = 1;
  std::vector<std::string> route_seen;  // SUMO's route at the last look
  std::string destination;              // the route's last edge as SUMO planned it
  int speed_mode = 31, lane_change_mode = 1621;
  libsumo::TraCIColor color;
  long off_road_run = 0;  // model steps
  // control-itra's checks (edges of the flags make events):
  bool colliding = false, off_road = false;
  uint64_t red_lights = 0;
};

}  // namespace

struct CoSim::Impl {
  Options opt;
  citra::Model model;
  citra::Map map;
  citra::Scene scene;
  std::string variant;
  double dt_model = 0.1, dt_sumo = 0.1;
  double wp_radius = 2.0;  // the model's waypoint radius (its step rules)
  int k = 1;
  std::regex id_re;
  bool has_re = false;
  std::vector<std::pair<std::string, int>> light_links;  // (tls, link index) per map light
  std::vector<uint32_t> light_states;
  std::unordered_map<std::string, Car> cars;
  std::unordered_map<uint64_t, std::string> by_agent;
  std::unordered_set<std::string> offered;                   // ids the selection has seen
  std::unordered_map<std::string, size_t> waiting_stop;      // handed back at a stop: stops left then
  std::unordered_map<std::string, std::string> pending_target;  // handed back off the net: destination to restore
  std::unordered_map<std::string, int> vtype_control;        // vType -> citra.control tristate
  std::unordered_map<std::string, double> vtype_rear_axle;   // vType -> citra.rearAxleOffset (< 0: unset)
  std::vector<uint64_t> host_ids;
  std::vector<citra_agent_state> host_states;
  std::vector<citra_agent_report> reports;
  std::set<std::pair<std::string, std::string>> sumo_colliding;  // pairs SUMO reported last step
  long driven_now = 0;
  Stats st;
  std::function<void(const std::string&, HandBack)> hand_back_cb;

  explicit Impl(Options o)
      : opt(std::move(o)),
        model(opt.model.empty() ? citra::Model::load_default() : citra::Model::load_file(opt.model)),
        map(citra::Map::load_sumo(net_path(opt))),
        scene(model, map, opt.seed) {
    scene.set_latent_scale(opt.latent_scale);  // rejects a scale outside [0, 4] with the library's message
    variant = model.variant();
    citra_step_rules rules = citra::sized<citra_step_rules>();
    citra::check(citra_scene_get_step_rules(scene.get(), &rules), "citra_scene_get_step_rules");
    dt_model = rules.dt;
    wp_radius = rules.waypoint_radius;
    dt_sumo = S::Simulation::getDeltaT();
    const double ratio = dt_sumo / dt_model;
    k = int(std::lround(ratio));
    if (k < 1 || std::fabs(ratio - k) > 1e-6) {
      char buf[320];
      std::snprintf(buf, sizeof buf,
                    "citra_sumo: SUMO's step length is %g s, but the model steps %g s at a time: run SUMO with "
                    "--step-length %g (or a whole multiple of it: each SUMO step then runs that many model steps)",
                    dt_sumo, dt_model, dt_model);
      throw std::runtime_error(buf);
    }
    if (!opt.select.id_regex.empty()) {
      id_re = std::regex(opt.select.id_regex, std::regex::ECMAScript);
      has_re = true;
    }
    for (const auto& id : map.light_ids()) {  // "TLID:LINKINDEX"
      const size_t c = id.rfind(':');
      light_links.push_back({id.substr(0, c), c == std::string::npos ? -1 : std::atoi(id.c_str() + c + 1)});
    }
    light_states.assign(light_links.size(), CITRA_LIGHT_STATE_OFF);
  }

  static std::string stop_key(const std::vector<libsumo::TraCINextStopData>& stops) {
    return stops.empty() ? "" : stops[0].lane + "@" + std::to_string(stops[0].endPos);
  }

  int vtype_param(const std::string& vtype) {
    auto it = vtype_control.find(vtype);
    if (it == vtype_control.end())
      it = vtype_control.emplace(vtype, tristate(S::VehicleType::getParameter(vtype, "citra.control"))).first;
    return it->second;
  }

  double rear_axle(const std::string& vtype, double length) {
    auto it = vtype_rear_axle.find(vtype);
    if (it == vtype_rear_axle.end()) {
      const std::string v = S::VehicleType::getParameter(vtype, "citra.rearAxleOffset");
      char* end = nullptr;
      const double x = v.empty() ? -1 : std::strtod(v.c_str(), &end);
      it = vtype_rear_axle.emplace(vtype, (end && *end == 0 && x > 0 && x < length) ? x : -1).first;
    }
    return it->second > 0 ? it->second : 0.3 * length;
  }

  bool wanted(const std::string& id, const std::string& vtype) {
    const Selection& s = opt.select;
    if (s.max_controlled >= 0 && driven_now >= s.max_controlled) return false;
    if (s.use_param) {
      int p = tristate(S::Vehicle::getParameter(id, "citra.control"));
      if (p < 0) p = vtype_param(vtype);
      if (p >= 0) return p == 1;
    }
    VehicleInfo info;
    info.id = id;
    info.vtype = vtype;
    info.vclass = S::Vehicle::getVehicleClass(id);
    info.time = S::Simulation::getTime();
    if (!s.vclasses.empty() && std::find(s.vclasses.begin(), s.vclasses.end(), info.vclass) == s.vclasses.end())
      return false;
    if (!s.vtypes.empty() && std::find(s.vtypes.begin(), s.vtypes.end(), vtype) == s.vtypes.end()) return false;
    if (has_re && !std::regex_match(id, id_re)) return false;
    if (info.time < s.begin || info.time > s.end) return false;
    const auto p = S::Vehicle::getPosition(id);
    info.x = p.x;
    info.y = p.y;
    if (s.use_region && !(p.x >= s.min_x && p.x <= s.max_x && p.y >= s.min_y && p.y <= s.max_y)) return false;
    if (s.share < 1.0 && !(double(stable_hash(id, opt.seed) >> 11) / double(1ull << 53) < s.share)) return false;
    if (s.predicate) {
      info.length = S::Vehicle::getLength(id);
      info.width = S::Vehicle::getWidth(id);
      return s.predicate(info);
    }
    return true;
  }

  citra_agent_state sumo_state(const std::string& id, double length) const {
    const auto p = S::Vehicle::getPosition(id);
    return citra::sumo::state_from_sumo(p.x, p.y, S::Vehicle::getAngle(id), S::Vehicle::getSpeed(id), length);
  }

  // Plans the waypoints from where the car is (route or next stop); false: nothing to follow.
  bool plan(const std::string& id, Car& c) {
    const auto stops = S::Vehicle::getStops(id, 1);
    c.stop_key = stop_key(stops);
    RoutePlan p = plan_route(id, opt.waypoint_spacing, stops.empty() ? nullptr : &stops[0], 0.5 * c.length, wp_radius);
    c.ends_at_stop = p.ends_at_stop;
    if (p.points.size() < 2) return false;
    c.wps = std::move(p.points);
    c.plan_edges = std::move(p.edges);
    c.off_plan_run = 0;
    c.wp_base = 0;
    c.wp_shown = SIZE_MAX;
    std::vector<citra_point> pts;
    pts.reserve(c.wps.size());
    for (const auto& w : c.wps) pts.push_back({w.x, w.y});
    scene.set_waypoints(c.agent, pts);
    return true;
  }

  // The model took another turn than its waypoints (or turned round): the car
  // has driven for a second along an edge its plan does not run on. Its old
  // waypoints now lie behind it or across blocks, so it is routed anew, the
  // way a navigation system would. An edge of the other direction that the
  // car merely drifted onto (heading against it) does not count.
  bool missed_turn(const std::string& id, Car& c) {
    const std::string road = S::Vehicle::getRoadID(id);  // one call per car and step while on plan
    bool off = !road.empty() && road[0] != ':' &&
               std::find(c.plan_edges.begin(), c.plan_edges.end(), road) == c.plan_edges.end();
    if (off) {
      const std::string lane = S::Vehicle::getLaneID(id);
      double d = lane.empty() ? 180.0
                              : std::fmod(std::fabs(S::Vehicle::getAngle(id) - S::Lane::getAngle(lane, S::Vehicle::getLanePosition(id))), 360.0);
      off = std::min(d, 360.0 - d) < 60.0;
    }
    c.off_plan_run = off ? c.off_plan_run + 1 : 0;
    return c.off_plan_run >= std::max(1L, std::lround(1.0 / dt_sumo));
  }

  // A route from the car's edge to its destination, and waypoints along it; false: none.
  bool replan_from_here(const std::string& id, Car& c) {
    st.missed_turns++;
    if (c.destination.empty()) return false;
    try {
      S::Vehicle::changeTarget(id, c.destination);
    } catch (const libsumo::TraCIException&) {
      return false;  // no way from here: SUMO drives it to the end of the route it has
    }
    c.route_seen = S::Vehicle::getRoute(id);  // our change, not a reroute to follow
    return plan(id, c);
  }

  // Makes `c` (known to the scene) a model-driven car; false leaves it to SUMO.
  bool drive(const std::string& id, Car& c) {
    if (!plan(id, c)) return false;
    c.driven = true;
    c.max_speed = S::Vehicle::getMaxSpeed(id);
    c.tau = S::Vehicle::getTau(id);
    c.decel = std::max(0.5, S::Vehicle::getDecel(id));
    c.speed_factor = S::Vehicle::getSpeedFactor(id);
    c.route_seen = S::Vehicle::getRoute(id);
    c.destination = c.route_seen.empty() ? "" : c.route_seen.back();
    c.speed_mode = S::Vehicle::getSpeedMode(id);
    c.lane_change_mode = S::Vehicle::getLaneChangeMode(id);
    c.off_road_run = 0;
    scene.set_state(c.agent, sumo_state(id, c.length));
    scene.set_control_mode(c.agent, CITRA_CONTROL_MODE_MODEL);
    S::Vehicle::setSpeedMode(id, 0);
    S::Vehicle::setLaneChangeMode(id, 0);
    if (opt.mark) {
      c.color = S::Vehicle::getColor(id);
      S::Vehicle::setParameter(id, "citra.controlled", "1");
      const auto& k4 = opt.color;
      S::Vehicle::setColor(id, libsumo::TraCIColor(k4[0], k4[1], k4[2], k4[3]));
    }
    if (!c.ever_driven) st.citra_vehicles++;
    c.ever_driven = true;
    driven_now++;
    return true;
  }

  void give_back(const std::string& id, Car& c, HandBack why) {
    if (!c.driven) return;
    c.driven = false;
    driven_now--;
    scene.set_control_mode(c.agent, CITRA_CONTROL_MODE_HOST);
    scene.clear_target_speed(c.agent);
    st.handed_back++;
    switch (why) {
      case HandBack::off_road: st.handed_back_off_road++; break;
      case HandBack::unplaceable: st.handed_back_unplaceable++; break;
      case HandBack::requested: st.handed_back_requested++; break;
      case HandBack::stop: st.handed_back_stop++; break;
      case HandBack::route_end: break;
    }
    S::Vehicle::setSpeedMode(id, c.speed_mode);
    S::Vehicle::setLaneChangeMode(id, c.lane_change_mode);
    // A car placed beside every lane (exact placement, keepRoute 2) is off
    // the net for SUMO, which cannot drive it: put it on the nearest lane
    // (keepRoute 0, applied at SUMO's next step), its destination after.
    if (S::Vehicle::getLaneID(id).empty()) {
      const auto p = S::Vehicle::getPosition(id);
      try {
        S::Vehicle::moveToXY(id, "", -1, p.x, p.y, S::Vehicle::getAngle(id), 0, 100.0);
      } catch (const libsumo::TraCIException&) {
      }
      if (!c.destination.empty()) pending_target[id] = c.destination;
    } else {
      restore_target(id, c.destination);
    }
    if (opt.mark) {
      S::Vehicle::setColor(id, c.color);
      S::Vehicle::setParameter(id, "citra.controlled", "0");
      S::Vehicle::setParameter(id, "citra.handBack", to_string(why));
    }
    if (why == HandBack::stop) drop_unreachable_stop(id, c);
    if (why == HandBack::stop && opt.retake_after_stop) waiting_stop[id] = S::Vehicle::getStops(id).size();
    if (hand_back_cb) hand_back_cb(id, why);
  }

  // m: how far before a stop write_back checks the brake gap (a TraCI call a car and step).
  static constexpr double kStopLookout = 100.0;

  // SUMO's brake gap (MSCFModel::brakeGap) is at most this.
  static double brake_gap(const Car& c, double speed) { return speed * c.tau + speed * speed / (2.0 * c.decel); }

  // SUMO ends its simulation with an error when a stop fails its own test
  // (MSBaseVehicle::addStop: position + brake gap before the stop's end),
  // which it applies again at the step after a placement that changed the
  // route. Cars are handed back in time for it (write_back); one that still
  // comes too fast, pushed on by the model within one step, has its stop
  // dropped (Stats::stops_dropped) rather than the simulation ended.
  void drop_unreachable_stop(const std::string& id, const Car& c) {
    const auto next = S::Vehicle::getStops(id, 1);
    const std::string lane = S::Vehicle::getLaneID(id);
    if (next.empty() || lane.empty() || S::Lane::getEdgeID(next[0].lane) != S::Lane::getEdgeID(lane)) return;
    if (S::Vehicle::getLanePosition(id) + brake_gap(c, S::Vehicle::getSpeed(id)) <= next[0].endPos) return;
    try {
      S::Vehicle::replaceStop(id, 0, "");
      st.stops_dropped++;
    } catch (const libsumo::TraCIException&) {
      // SUMO refused: it reports the stop as it would have.
    }
  }

  // An exact placement off the route makes SUMO replace the route by the
  // edges it mapped the car to: a handed-back car gets its destination back.
  static void restore_target(const std::string& id, const std::string& destination) {
    if (destination.empty()) return;
    const auto r = S::Vehicle::getRoute(id);
    if (!r.empty() && r.back() == destination) return;
    try {
      S::Vehicle::changeTarget(id, destination);
    } catch (const libsumo::TraCIException&) {
      // No way from here to there: SUMO drives it to its route's end.
    }
  }

  void forget(const std::string& id) {
    auto it = cars.find(id);
    if (it == cars.end()) return;
    scene.remove_agent(it->second.agent);
    if (it->second.driven) driven_now--;
    by_agent.erase(it->second.agent);
    cars.erase(it);
    waiting_stop.erase(id);
    pending_target.erase(id);
  }

  void add(const std::string& id) {
    Car c;
    const std::string vtype = S::Vehicle::getTypeID(id);
    c.length = S::Vehicle::getLength(id);
    citra_agent_config body = citra::default_agent_config();
    body.length = c.length;
    body.width = S::Vehicle::getWidth(id);
    body.rear_axle_offset = rear_axle(vtype, c.length);
    c.agent = scene.add_agent(sumo_state(id, c.length), CITRA_CONTROL_MODE_HOST, &body);
    by_agent[c.agent] = id;
    const bool first = offered.insert(id).second;  // a car back from a teleport is not offered again
    Car& ref = cars.emplace(id, std::move(c)).first->second;
    if (first) {
      if (!(wanted(id, vtype) && drive(id, ref))) st.sumo_vehicles++;
    }
  }

  // Vehicles that came and went, reroutes, SUMO-driven states into the scene.
  void sync() {
    const auto ids = S::Vehicle::getIDList();
    std::unordered_set<std::string> present(ids.begin(), ids.end());
    std::unordered_set<std::string> arrived;
    for (const auto& a : S::Simulation::getArrivedIDList()) arrived.insert(a);
    std::vector<std::string> gone;
    for (const auto& kv : cars)
      if (!present.count(kv.first)) gone.push_back(kv.first);
    for (const auto& id : gone) {
      const Car& c = cars.at(id);
      if (c.driven) st.removed_by_sumo++;
      else if (arrived.count(id) && !c.ever_driven) st.sumo_arrived++;
      forget(id);
    }
    host_ids.clear();
    host_states.clear();
    for (const auto& id : ids) {
      auto it = cars.find(id);
      if (it == cars.end()) {
        add(id);
        continue;
      }
      Car& c = it->second;
      if (!c.driven) {
        host_ids.push_back(c.agent);
        host_states.push_back(sumo_state(id, c.length));
        continue;
      }
      // A route SUMO changed (rerouting device, rerouter, a TraCI call) is
      // followed. Our own exact placement off the route also changes it, to
      // one or two edges around where SUMO mapped the car ([previous edge,
      // mapped edge], the two edges a junction lane joins, an edge of the
      // opposite direction): a change to at most two edges that does not end
      // at the destination, or that ends where the car is, or made while it
      // is on a junction, is taken as that, not as a reroute.
      auto r = S::Vehicle::getRoute(id);
      if (r != c.route_seen) {
        const std::string road = S::Vehicle::getRoadID(id);
        const bool ours = !r.empty() && r.size() <= 2 &&
                          (r.back() != c.destination || r.back() == road || (!road.empty() && road[0] == ':'));
        if (!ours) {
#ifdef CITRA_SUMO_DEBUG
          std::fprintf(stderr, "reroute %s on %s:", id.c_str(), road.c_str());
          for (const auto& e : c.route_seen) std::fprintf(stderr, " %s", e.c_str());
          std::fprintf(stderr, " ->");
          for (const auto& e : r) std::fprintf(stderr, " %s", e.c_str());
          std::fprintf(stderr, "\n");
#endif
          st.rerouted++;
          c.destination = r.empty() ? "" : r.back();
          if (!plan(id, c)) {
            c.route_seen = r;
            give_back(id, c, c.ends_at_stop ? HandBack::stop : HandBack::route_end);
            continue;
          }
        }
        c.route_seen = std::move(r);
      }
      // A stop added or removed (by a TraCI client, a rerouter): re-plan.
      if (stop_key(S::Vehicle::getStops(id, 1)) != c.stop_key && !plan(id, c)) {
        give_back(id, c, c.ends_at_stop ? HandBack::stop : HandBack::route_end);
        continue;
      }
      if (missed_turn(id, c) && !replan_from_here(id, c)) give_back(id, c, HandBack::route_end);
    }
    scene.set_states(host_ids, host_states);
    for (auto it = pending_target.begin(); it != pending_target.end();) {
      if (!S::Vehicle::getLaneID(it->first).empty()) {
        restore_target(it->first, it->second);
        it = pending_target.erase(it);
      } else {
        ++it;
      }
    }
    // Cars handed back at a stop: taken again once SUMO has done the stop.
    std::vector<std::string> retake;
    for (const auto& kv : waiting_stop) {
      auto it = cars.find(kv.first);
      if (it == cars.end() || it->second.driven) continue;
      if ((S::Vehicle::getStopState(kv.first) & 1) == 0 && S::Vehicle::getStops(kv.first).size() < kv.second)
        retake.push_back(kv.first);
    }
    for (const auto& id : retake) {
      waiting_stop.erase(id);
      if (drive(id, cars.at(id))) st.retaken++;
    }
  }

  void mirror_lights() {
    if (light_links.empty()) return;
    std::unordered_map<std::string, std::string> states;
    for (size_t i = 0; i < light_links.size(); i++) {
      const auto& [tls, link] = light_links[i];
      auto it = states.find(tls);
      if (it == states.end()) it = states.emplace(tls, S::TrafficLight::getRedYellowGreenState(tls)).first;
      light_states[i] = link >= 0 && size_t(link) < it->second.size() ? light_state(it->second[link], opt.minor_green)
                                                                       : CITRA_LIGHT_STATE_OFF;
    }
    scene.set_lights(light_states);
  }

  bool is_driven_agent(uint64_t agent) const {
    auto it = by_agent.find(agent);
    return it != by_agent.end() && cars.at(it->second).driven;
  }

  // Events of the last model step (the edges of control-itra's flags).
  void count_events() {
    scene.agents(reports);
    for (const auto& r : reports) {
      Car& c = cars.at(by_agent.at(r.id));
      if (r.collision && !c.colliding) {
        if (c.driven) {
          st.citra_collisions++;
          (is_driven_agent(r.collided_with) ? st.citra_collisions_with_citra : st.citra_collisions_with_sumo)++;
        } else {
          st.sumo_collisions++;
          if (is_driven_agent(r.collided_with)) st.sumo_collisions_with_citra++;
        }
      }
      if (r.off_road && !c.off_road) (c.driven ? st.citra_off_road : st.sumo_off_road)++;
      if (r.red_light_violations > c.red_lights)
        (c.driven ? st.citra_red_lights : st.sumo_red_lights) += r.red_light_violations - c.red_lights;
      c.colliding = r.collision;
      c.off_road = r.off_road;
      c.red_lights = r.red_light_violations;
      if (c.driven) c.off_road_run = r.off_road ? c.off_road_run + 1 : 0;
    }
  }

  // Driven cars: waypoint bookkeeping, hand-backs, placement in SUMO.
  void write_back() {
    const long off_road_limit = opt.off_road_hand_back_s > 0 ? long(std::ceil(opt.off_road_hand_back_s / dt_model)) : -1;
    std::vector<std::pair<std::string, HandBack>> back;
    for (const auto& r : reports) {
      const std::string& id = by_agent.at(r.id);
      Car& c = cars.at(id);
      if (!c.driven) continue;
      size_t cur = c.wp_base + r.waypoints_reached;  // index in c.wps of the waypoint shown now
      // The last waypoint passed within the skip radius without being reached counts as reached:
      // driving on would take the car past its stop (which SUMO then refuses) or off its route.
      if (cur + 1 == c.wps.size() && cur > 0) {
        const RoutePoint& a = c.wps[cur - 1];
        const RoutePoint& b = c.wps[cur];
        const double ex = r.state.x - b.x, ey = r.state.y - b.y;
        if (ex * (b.x - a.x) + ey * (b.y - a.y) > 0 && std::hypot(ex, ey) < opt.waypoint_skip_radius) cur++;
      }
      // Near a stop: SUMO takes the car back while it can still brake for the
      // stop by its own rule (drop_unreachable_stop), 2 m to spare, at the
      // faster of the model's speed and SUMO's (which SUMO derives from the
      // last placement's displacement).
      if (c.ends_at_stop && cur < c.wps.size()) {
        const double left = c.wps[cur].to_end + std::hypot(r.state.x - c.wps[cur].x, r.state.y - c.wps[cur].y);
        if (left < kStopLookout && left <= brake_gap(c, std::max(r.state.speed, S::Vehicle::getSpeed(id))) + 2.0)
          cur = c.wps.size();
      }
      if (cur >= c.wps.size()) {
        if (!c.ends_at_stop) st.citra_reached_end++;
        back.push_back({id, c.ends_at_stop ? HandBack::stop : HandBack::route_end});
        continue;
      }
      if (off_road_limit >= 0 && c.off_road_run > off_road_limit) {
        back.push_back({id, HandBack::off_road});
        continue;
      }
      // A waypoint passed within the skip radius without being reached: skip it.
      if (cur + 1 < c.wps.size()) {
        const RoutePoint& a = c.wps[cur];
        const RoutePoint& b = c.wps[cur + 1];
        const double dx = b.x - a.x, dy = b.y - a.y, ex = r.state.x - a.x, ey = r.state.y - a.y;
        if (ex * dx + ey * dy > 0 && std::hypot(ex, ey) < opt.waypoint_skip_radius) {
          cur++;
          c.wp_base = cur;
          std::vector<citra_point> pts;
          for (size_t i = cur; i < c.wps.size(); i++) pts.push_back({c.wps[i].x, c.wps[i].y});
          scene.set_waypoints(r.id, pts);
          st.waypoints_skipped++;
        }
      }
      if (cur != c.wp_shown) {
        c.wp_shown = cur;
        if (opt.target_speed == TargetSpeed::lane_limit)
          scene.set_target_speed(r.id, std::max(0.0, std::min(c.max_speed, c.speed_factor * c.wps[cur].speed_limit)));
      }
      const citra::sumo::FrontPose f = citra::sumo::front_from_state(r.state, c.length);
      try {
        S::Vehicle::moveToXY(id, "", -1, f.x, f.y, f.angle, 2, opt.match_radius);
      } catch (const libsumo::TraCIException&) {
        back.push_back({id, HandBack::unplaceable});
      }
    }
    for (const auto& [id, why] : back) give_back(id, cars.at(id), why);
  }

  void update() {
    auto t0 = Clock::now();
    st.sumo_teleports += S::Simulation::getStartingTeleportNumber();
    // SUMO's collisions, one per pair when it begins (SUMO lists it every step it lasts).
    std::set<std::pair<std::string, std::string>> now;
    for (const auto& c : S::Simulation::getCollisions()) now.insert(std::minmax(c.collider, c.victim));
    for (const auto& p : now)
      if (!sumo_colliding.count(p)) st.sumo_collisions_reported++;
    sumo_colliding.swap(now);
    sync();
    mirror_lights();
    st.t_mirror += since(t0);
    t0 = Clock::now();
    for (int j = 0; j < k; j++) {
      if (j > 0 && !host_ids.empty()) {
        // Sub-steps: SUMO's cars move on at constant speed and heading.
        std::vector<citra_agent_state> s = host_states;
        for (auto& h : s) {
          h.x += j * dt_model * h.speed * std::cos(h.heading);
          h.y += j * dt_model * h.speed * std::sin(h.heading);
        }
        scene.set_states(host_ids, s);
      }
      scene.step();
      st.model_steps++;
      count_events();
    }
    st.t_model += since(t0);
    t0 = Clock::now();
    write_back();
    st.t_write_back += since(t0);
    st.steps++;
    st.agent_steps += double(cars.size());
    st.max_agents = std::max<long>(st.max_agents, long(cars.size()));
  }
};

CoSim::CoSim(Options opt) : impl_(new Impl(std::move(opt))) {}
CoSim::~CoSim() = default;

void CoSim::step() {
  const auto t0 = Clock::now();
  S::Simulation::step();
  impl_->st.t_sumo += since(t0);
  impl_->update();
}

void CoSim::update() { impl_->update(); }

bool CoSim::take(const std::string& id) {
  auto it = impl_->cars.find(id);
  if (it == impl_->cars.end()) {
    const auto ids = S::Vehicle::getIDList();
    if (std::find(ids.begin(), ids.end(), id) == ids.end()) return false;
    impl_->offered.insert(id);
    Car c;
    const std::string vtype = S::Vehicle::getTypeID(id);
    c.length = S::Vehicle::getLength(id);
    citra_agent_config body = citra::default_agent_config();
    body.length = c.length;
    body.width = S::Vehicle::getWidth(id);
    body.rear_axle_offset = impl_->rear_axle(vtype, c.length);
    c.agent = impl_->scene.add_agent(impl_->sumo_state(id, c.length), CITRA_CONTROL_MODE_HOST, &body);
    impl_->by_agent[c.agent] = id;
    it = impl_->cars.emplace(id, std::move(c)).first;
  }
  if (it->second.driven) return false;
  impl_->waiting_stop.erase(id);
  return impl_->drive(id, it->second);
}

bool CoSim::hand_back(const std::string& id) {
  auto it = impl_->cars.find(id);
  if (it == impl_->cars.end() || !it->second.driven) return false;
  impl_->give_back(id, it->second, HandBack::requested);
  return true;
}

void CoSim::hand_back_all() {
  for (const auto& id : driven()) hand_back(id);
}

bool CoSim::is_driven(const std::string& id) const {
  auto it = impl_->cars.find(id);
  return it != impl_->cars.end() && it->second.driven;
}

std::vector<std::string> CoSim::driven() const {
  std::vector<std::string> out;
  for (const auto& kv : impl_->cars)
    if (kv.second.driven) out.push_back(kv.first);
  std::sort(out.begin(), out.end());
  return out;
}

void CoSim::on_hand_back(std::function<void(const std::string&, HandBack)> f) { impl_->hand_back_cb = std::move(f); }
const Stats& CoSim::stats() const { return impl_->st; }
double CoSim::step_length() const { return impl_->dt_sumo; }
int CoSim::substeps() const { return impl_->k; }
std::string CoSim::model_variant() const { return impl_->variant; }
const citra::Map& CoSim::map() const { return impl_->map; }
const citra::Scene& CoSim::scene() const { return impl_->scene; }

}  // namespace sumo
}  // namespace citra
