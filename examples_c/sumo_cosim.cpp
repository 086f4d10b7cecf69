// sumo_cosim.cpp: SUMO (libsumo, in-process) and control-itra driving one
// road network together.
//
// - SUMO loads the scenario (net + routes, or a .sumocfg) and inserts the
//   vehicles; the same .net.xml is loaded as a citra map (same coordinates).
// - A chosen share of the passenger cars (a stable hash of id and seed) is
//   handed to control-itra: waypoints every --spacing metres along the lanes
//   of its SUMO route (internal junction lanes included), target speed
//   min(vType maxSpeed, speedFactor * the lane's limit) of the lane its current
//   waypoint lies on. SUMO drives the rest; they are mirrored into the scene
//   as host-driven agents every step. Traffic lights are mirrored from SUMO.
// - control-itra cars are written back with Vehicle::moveToXY (keepRoute 2:
//   exact placement), speed mode 0 and lane-change mode 0, so SUMO does not
//   fight them; SUMO's own cars see them on the lanes and react.
// - When a citra car reaches its last waypoint it is removed (arrived).
//
// Frame conversions (front bumper / navigational degrees <-> box centre /
// radians) are citra::sumo in include/citra.hpp (tested by tests/sumo/test_frames.cpp).
//
// Exit status: 0 on a completed run (collisions and off-road events are
// reported, not failures), 2 on a citra error, 3 on a SUMO error, 4 otherwise.
//
//   usage: sumo_cosim --net N.net.xml (--routes R.rou.xml | --sumocfg C.sumocfg)
//                     [--share 0.5] [--steps 1200] [--seed 1] [--spacing 8]
//                     [--png out.png] [--png-every K] [--max-citra N] [--sumo-arg ARG]...
#include <libsumo/libsumo.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "citra.hpp"

namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

struct Options {
  std::string net, routes, sumocfg, png, model;  // model: ONNX file ("" = the embedded default)
  std::vector<std::string> sumo_args;
  double share = 0.5;
  long steps = 1200;
  uint64_t seed = 1;
  double spacing = 8.0;
  long png_every = 0;
  long max_citra = -1;  // at most this many citra cars at once (-1: no limit)
  bool verbose = false;
};

[[noreturn]] void usage(const char* msg) {
  std::fprintf(stderr,
               "sumo_cosim: %s\nusage: sumo_cosim --net N.net.xml (--routes R.rou.xml | --sumocfg C.sumocfg)\n"
               "  [--share F] [--steps N] [--seed S] [--spacing M] [--png P] [--png-every K]\n"
               "  [--max-citra N] [--model FILE.onnx] [--sumo-arg ARG]... [--verbose]\n",
               msg);
  std::exit(4);
}

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; i++) {
    std::string a = argv[i];
    auto val = [&]() -> std::string {
      if (i + 1 >= argc) usage(("missing value for " + a).c_str());
      return argv[++i];
    };
    if (a == "--net") o.net = val();
    else if (a == "--routes") o.routes = val();
    else if (a == "--sumocfg") o.sumocfg = val();
    else if (a == "--share") o.share = std::atof(val().c_str());
    else if (a == "--steps") o.steps = std::atol(val().c_str());
    else if (a == "--seed") o.seed = std::strtoull(val().c_str(), nullptr, 10);
    else if (a == "--spacing") o.spacing = std::atof(val().c_str());
    else if (a == "--png") o.png = val();
    else if (a == "--png-every") o.png_every = std::atol(val().c_str());
    else if (a == "--max-citra") o.max_citra = std::atol(val().c_str());
    else if (a == "--sumo-arg") o.sumo_args.push_back(val());
    else if (a == "--model") o.model = val();
    else if (a == "--verbose") o.verbose = true;
    else usage(("unknown argument " + a).c_str());
  }
  if (o.net.empty() || (o.routes.empty() && o.sumocfg.empty())) usage("--net and --routes or --sumocfg are required");
  if (!(o.share >= 0 && o.share <= 1)) usage("--share must be in [0, 1]");
  if (!(o.spacing >= 2)) usage("--spacing must be >= 2 m");
  return o;
}

// FNV-1a: a hash that is the same on every platform and run.
uint64_t stable_hash(const std::string& s, uint64_t seed) {
  uint64_t h = 1469598103934665603ull ^ (seed * 0x9E3779B97F4A7C15ull);
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
  h ^= h >> 33;
  h *= 0xff51afd7ed558ccdull;
  h ^= h >> 33;
  return h;
}

// moveToXY looks for a lane to map a car to within this radius (SUMO's
// default, 100 m, makes the search several times slower in a city); a car
// farther than this from any lane cannot be placed and is abandoned.
constexpr double kMatchRadius = 15.0;

struct Waypoint {
  citra_point p;
  double speed_limit;  // of the lane the point lies on, m/s
};

struct Vehicle {
  uint64_t agent = 0;
  bool citra = false;
  double length = 5;
  std::vector<Waypoint> wps;  // citra cars: the whole route
  size_t wp_base = 0;         // index in wps of the scene's waypoint 0
  size_t wp_shown = SIZE_MAX; // wps index whose lane sets the target speed now
  double max_speed = 0, speed_factor = 1;
  bool colliding = false, off_road = false;
  uint64_t red_lights = 0;
  long off_road_run = 0;
};

struct Stats {
  long citra_vehicles = 0, sumo_vehicles = 0;
  long citra_collisions = 0, sumo_collisions = 0;      // agent-level: a box starts overlapping another
  long citra_collisions_with_citra = 0, citra_collisions_with_sumo = 0, sumo_collisions_with_citra = 0;
  long citra_off_road = 0, sumo_off_road = 0;           // events: a box leaves the drivable area
  long citra_red_lights = 0, sumo_red_lights = 0;
  long citra_reached_end = 0, sumo_arrived = 0;
  long citra_abandoned = 0;                             // off road 5 s, or SUMO could not place it
  long citra_removed_by_sumo = 0, sumo_removed_other = 0;
  long waypoints_skipped = 0;
  long teleports = 0, sumo_reported_collisions = 0;
  long steps = 0, max_agents = 0;
  double agent_steps = 0;
  std::vector<double> t_total, t_sumo, t_citra, t_glue, t_in;
};

// Appends lane `lane`'s shape to `out`, from arc position `from` on.
void append_lane(const std::string& lane, double from, std::vector<Waypoint>& out) {
  const double limit = libsumo::Lane::getMaxSpeed(lane);
  const auto shape = libsumo::Lane::getShape(lane).value;
  double s = 0;
  for (size_t i = 0; i < shape.size(); i++) {
    if (i > 0) s += std::hypot(shape[i].x - shape[i - 1].x, shape[i].y - shape[i - 1].y);
    if (s >= from) out.push_back({{shape[i].x, shape[i].y}, limit});
  }
}

// The lane of `edge` to drive on towards `next_edge` (the one with a link
// there, nearest to `prefer` in index); fills `via`/`to` with the link.
std::string pick_lane(const std::string& edge, const std::string& next_edge, int prefer, std::string& via,
                      std::string& to) {
  const int n = libsumo::Edge::getLaneNumber(edge);
  int best = -1;
  for (int k = 0; k < n; k++) {
    const std::string lane = edge + "_" + std::to_string(k);
    for (const auto& link : libsumo::Lane::getLinks(lane)) {
      if (libsumo::Lane::getEdgeID(link.approachedLane) == next_edge &&
          (best < 0 || std::abs(k - prefer) < std::abs(best - prefer))) {
        best = k;
        via = link.approachedInternal;
        to = link.approachedLane;
      }
    }
  }
  if (best < 0) return "";
  return edge + "_" + std::to_string(best);
}

// Points along the vehicle's SUMO route from where it is, every `spacing` m.
std::vector<Waypoint> route_waypoints(const std::string& veh, double spacing) {
  const auto route = libsumo::Vehicle::getRoute(veh);
  const int idx = std::max(0, libsumo::Vehicle::getRouteIndex(veh));
  std::string lane = libsumo::Vehicle::getLaneID(veh);
  double pos = libsumo::Vehicle::getLanePosition(veh);
  std::vector<Waypoint> dense;
  for (size_t k = idx; k < route.size(); k++) {
    const std::string& edge = route[k];
    if (lane.empty() || libsumo::Lane::getEdgeID(lane) != edge) lane = edge + "_0", pos = 0;
    std::string via, to;
    if (k + 1 < route.size()) {
      const int cur = std::atoi(lane.substr(lane.rfind('_') + 1).c_str());
      std::string pick = pick_lane(edge, route[k + 1], cur, via, to);
      if (pick.empty()) break;  // no connection: the route ends here for us
      if (pick != lane) pos += 0.5 * std::max(0.0, libsumo::Lane::getLength(pick) - pos);  // change lanes mid-edge
      lane = pick;
    }
    append_lane(lane, pos, dense);
    // Internal lanes through the junction (a chain for internal junctions).
    for (int guard = 0; !via.empty() && via[0] == ':' && guard < 8; guard++) {
      append_lane(via, 0, dense);
      std::string next;
      for (const auto& l : libsumo::Lane::getLinks(via))
        if (!l.approachedLane.empty() && l.approachedLane[0] == ':') next = l.approachedLane;
      via = next;
    }
    lane = to;
    pos = 0;
  }
  // Resample every `spacing` metres; end 1 m before the route's end.
  std::vector<Waypoint> out;
  if (dense.size() < 2) return out;
  double total = 0;
  for (size_t i = 1; i < dense.size(); i++) total += std::hypot(dense[i].p.x - dense[i - 1].p.x, dense[i].p.y - dense[i - 1].p.y);
  const double end = total - 1.0;
  double next = std::min(spacing, end), s = 0;
  for (size_t i = 1; i < dense.size() && next <= end + 1e-9; i++) {
    const double dx = dense[i].p.x - dense[i - 1].p.x, dy = dense[i].p.y - dense[i - 1].p.y;
    const double seg = std::hypot(dx, dy);
    while (seg > 0 && next <= s + seg && next <= end + 1e-9) {
      const double u = (next - s) / seg;
      out.push_back({{dense[i - 1].p.x + u * dx, dense[i - 1].p.y + u * dy}, dense[i].speed_limit});
      if (next >= end) next = end + 1;  // done
      else next = std::min(next + spacing, end);
    }
    s += seg;
  }
  return out;
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, size_t(q * (v.size() - 1) + 0.5))];
}
double mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? 0 : s / v.size();
}

class CoSim {
 public:
  explicit CoSim(const Options& o)
      : opt_(o), model_(o.model.empty() ? citra::Model::load_default() : citra::Model::load_file(o.model)), map_(citra::Map::load_sumo(o.net)), scene_(model_, map_, o.seed) {
    // Light ids are "TLID:LINKINDEX"; split at the last ':'.
    for (const auto& id : map_.light_ids()) {
      const size_t c = id.rfind(':');
      light_links_.push_back({id.substr(0, c), std::atoi(id.c_str() + c + 1)});
    }
    light_states_.assign(light_links_.size(), CITRA_LIGHT_STATE_OFF);
  }

  void start_sumo() {
    std::vector<std::string> args;  // no program name for libsumo
    if (!opt_.sumocfg.empty()) args.insert(args.end(), {"-c", opt_.sumocfg});
    args.insert(args.end(), {"-n", opt_.net});
    if (!opt_.routes.empty()) args.insert(args.end(), {"-r", opt_.routes});
    args.insert(args.end(), {"--step-length", "0.1", "--seed", std::to_string(opt_.seed), "--no-step-log", "true",
                             "--collision.action", "warn"});
    if (!opt_.verbose) args.insert(args.end(), {"--no-warnings", "true"});
    args.insert(args.end(), opt_.sumo_args.begin(), opt_.sumo_args.end());
    libsumo::Simulation::load(args);
  }

  void run() {
    start_sumo();
    citra_info_ = model_.variant();
    for (long step = 0; step < opt_.steps; step++) {
      const auto t0 = Clock::now();
      libsumo::Simulation::step();
      const double t_sumo = seconds_since(t0);
      st_.teleports += libsumo::Simulation::getStartingTeleportNumber();
      st_.sumo_reported_collisions += libsumo::Simulation::getCollidingVehiclesNumber();

      const auto t1 = Clock::now();
      sync_vehicles();
      mirror_lights();
      const double t_glue1 = seconds_since(t1);

      const auto t2 = Clock::now();
      scene_.step();
      const double t_citra = seconds_since(t2);

      const auto t3 = Clock::now();
      write_back();
      const double t_back = seconds_since(t3);
      const double t_glue = t_glue1 + t_back;

      st_.steps++;
      st_.agent_steps += vehicles_.size();
      st_.max_agents = std::max<long>(st_.max_agents, vehicles_.size());
      st_.t_sumo.push_back(t_sumo);
      st_.t_citra.push_back(t_citra);
      st_.t_glue.push_back(t_glue);
      st_.t_in.push_back(t_glue1);
      st_.t_total.push_back(seconds_since(t0));
      if (opt_.png_every > 0 && !opt_.png.empty() && step % opt_.png_every == 0) write_png(frame_name(step));
      if (opt_.verbose && step % 100 == 0)
        std::printf("t %6.1f s: %zu vehicles (%ld citra now)\n", libsumo::Simulation::getTime(), vehicles_.size(),
                    citra_now_);
      if (libsumo::Simulation::getMinExpectedNumber() == 0 && vehicles_.empty()) break;
    }
    if (!opt_.png.empty()) write_png(opt_.png);
    if (opt_.verbose) {
      for (const auto& id : libsumo::Vehicle::getIDList()) {
        const auto leader = libsumo::Vehicle::getLeader(id, 50);
        std::printf("  left: %s %s lane %s pos %.1f speed %.2f waiting %.0f s leader '%s' gap %.1f\n", id.c_str(),
                    vehicles_.count(id) && vehicles_.at(id).citra ? "citra" : "sumo",
                    libsumo::Vehicle::getLaneID(id).c_str(), libsumo::Vehicle::getLanePosition(id),
                    libsumo::Vehicle::getSpeed(id), libsumo::Vehicle::getWaitingTime(id), leader.first.c_str(),
                    leader.second);
      }
    }
    libsumo::Simulation::close();
  }

  void report() const {
    const Stats& s = st_;
    std::printf("co-simulation report (model '%s', share %.2f, seed %llu)\n", citra_info_.c_str(), opt_.share,
                (unsigned long long)opt_.seed);
    std::printf("  steps                 %ld (%.1f s simulated), %.0f vehicle-steps, at most %ld vehicles at once\n",
                s.steps, s.steps * 0.1, s.agent_steps, s.max_agents);
    std::printf("  vehicles              control-itra %ld, SUMO %ld\n", s.citra_vehicles, s.sumo_vehicles);
    std::printf("  collisions            control-itra %ld (with citra %ld, with SUMO %ld); SUMO-driven %ld (with citra %ld)\n",
                s.citra_collisions, s.citra_collisions_with_citra, s.citra_collisions_with_sumo, s.sumo_collisions,
                s.sumo_collisions_with_citra);
    std::printf("                        (events: a car's box starts to overlap another's, as citra checks them)\n");
    std::printf("  off-road events       control-itra %ld, SUMO-driven %ld\n", s.citra_off_road, s.sumo_off_road);
    std::printf("  red lights run        control-itra %ld, SUMO-driven %ld\n", s.citra_red_lights, s.sumo_red_lights);
    std::printf("  reached route end     control-itra %ld, SUMO %ld (arrived)\n", s.citra_reached_end, s.sumo_arrived);
    std::printf("  citra cars abandoned  %ld (5 s off road, or SUMO could not place them); removed by SUMO %ld\n",
                s.citra_abandoned, s.citra_removed_by_sumo);
    std::printf("  waypoints skipped     %ld (passed within 6 m without being reached)\n", s.waypoints_skipped);
    std::printf("  SUMO teleports        %ld; SUMO-detected collisions %ld\n", s.teleports, s.sumo_reported_collisions);
    std::printf("  wall time per step    mean %.2f ms, p50 %.2f, p95 %.2f, max %.2f\n", 1e3 * mean(s.t_total),
                1e3 * percentile(s.t_total, 0.5), 1e3 * percentile(s.t_total, 0.95), 1e3 * percentile(s.t_total, 1.0));
    std::printf("    of which (means)    SUMO step %.2f ms, citra step %.2f ms, mirroring in %.2f ms, write-back %.2f ms\n",
                1e3 * mean(s.t_sumo), 1e3 * mean(s.t_citra), 1e3 * mean(s.t_in),
                1e3 * (mean(s.t_glue) - mean(s.t_in)));
    double total = 0;
    for (double t : s.t_total) total += t;
    std::printf("  real-time factor      %.1fx (%.1f s simulated in %.2f s)\n", total > 0 ? s.steps * 0.1 / total : 0,
                s.steps * 0.1, total);
  }

 private:
  std::string frame_name(long step) const {
    std::string p = opt_.png;
    const size_t dot = p.rfind(".png");
    char buf[32];
    std::snprintf(buf, sizeof buf, "_%05ld", step);
    return dot == std::string::npos ? p + buf : p.substr(0, dot) + buf + ".png";
  }

  void write_png(const std::string& path) const {
    const citra_bounds b = map_.bounds();
    const double w = b.max_x - b.min_x + 20, h = b.max_y - b.min_y + 20;
    const double mpp = std::max({w / 1000.0, h / 1000.0, 0.1});
    citra_view v{};
    v.center_x = 0.5 * (b.min_x + b.max_x);
    v.center_y = 0.5 * (b.min_y + b.max_y);
    v.meters_per_pixel = mpp;
    v.width = uint32_t(std::min(1000.0, std::ceil(w / mpp)));
    v.height = uint32_t(std::min(1000.0, std::ceil(h / mpp)));
    scene_.write_png(v, path);
  }

  bool wants_citra(const std::string& id) {
    if (opt_.max_citra >= 0 && citra_now_ >= opt_.max_citra) return false;
    if (libsumo::Vehicle::getVehicleClass(id) != "passenger") return false;
    return double(stable_hash(id, opt_.seed) >> 11) / double(1ull << 53) < opt_.share;
  }

  citra_agent_state sumo_state(const std::string& id, double length) {
    const auto p = libsumo::Vehicle::getPosition(id);
    return citra::sumo::state_from_sumo(p.x, p.y, libsumo::Vehicle::getAngle(id), libsumo::Vehicle::getSpeed(id),
                                        length);
  }

  void remove(const std::string& id) {
    auto it = vehicles_.find(id);
    if (it == vehicles_.end()) return;
    scene_.remove_agent(it->second.agent);
    if (it->second.citra) citra_now_--;
    by_agent_.erase(it->second.agent);
    vehicles_.erase(it);
  }

  // Vehicles that appeared or vanished in SUMO; SUMO-driven states into the scene.
  void sync_vehicles() {
    const auto ids = libsumo::Vehicle::getIDList();
    std::unordered_set<std::string> present(ids.begin(), ids.end());
    std::unordered_set<std::string> arrived;
    for (const auto& a : libsumo::Simulation::getArrivedIDList()) arrived.insert(a);
    std::vector<std::string> gone;
    for (const auto& kv : vehicles_)
      if (!present.count(kv.first)) gone.push_back(kv.first);
    for (const auto& id : gone) {
      const bool citra = vehicles_[id].citra;
      if (citra) st_.citra_removed_by_sumo++;
      else if (arrived.count(id)) st_.sumo_arrived++;
      else st_.sumo_removed_other++;  // teleporting, or removed otherwise
      remove(id);
    }
    host_ids_.clear();
    host_states_.clear();
    for (const auto& id : ids) {
      auto it = vehicles_.find(id);
      if (it == vehicles_.end()) {
        add_vehicle(id);
        continue;
      }
      if (!it->second.citra) {
        host_ids_.push_back(it->second.agent);
        host_states_.push_back(sumo_state(id, it->second.length));
      }
    }
    scene_.set_states(host_ids_, host_states_);
  }

  void add_vehicle(const std::string& id) {
    Vehicle v;
    v.length = libsumo::Vehicle::getLength(id);
    citra_agent_config body = citra::default_agent_config();
    body.length = v.length;
    body.width = libsumo::Vehicle::getWidth(id);
    body.rear_axle_offset = 0.3 * v.length;
    const citra_agent_state s = sumo_state(id, v.length);
    v.citra = wants_citra(id);
    if (v.citra) {
      v.wps = route_waypoints(id, opt_.spacing);
      if (v.wps.size() < 2) v.citra = false;  // nothing to follow: leave it to SUMO
    }
    v.agent = scene_.add_agent(s, v.citra ? CITRA_CONTROL_MODE_MODEL : CITRA_CONTROL_MODE_HOST, &body);
    if (v.citra) {
      v.max_speed = libsumo::Vehicle::getMaxSpeed(id);
      v.speed_factor = libsumo::Vehicle::getSpeedFactor(id);
      std::vector<citra_point> pts;
      for (const auto& w : v.wps) pts.push_back(w.p);
      scene_.set_waypoints(v.agent, pts);
      libsumo::Vehicle::setSpeedMode(id, 0);
      libsumo::Vehicle::setLaneChangeMode(id, 0);
      st_.citra_vehicles++;
      citra_now_++;
    } else {
      st_.sumo_vehicles++;
    }
    by_agent_[v.agent] = id;
    vehicles_.emplace(id, std::move(v));
  }

  void mirror_lights() {
    if (light_links_.empty()) return;
    std::unordered_map<std::string, std::string> states;
    for (size_t i = 0; i < light_links_.size(); i++) {
      const auto& [tls, link] = light_links_[i];
      auto it = states.find(tls);
      if (it == states.end()) it = states.emplace(tls, libsumo::TrafficLight::getRedYellowGreenState(tls)).first;
      light_states_[i] = link >= 0 && size_t(link) < it->second.size()
                             ? citra::sumo::light_from_char(it->second[link])
                             : CITRA_LIGHT_STATE_OFF;
    }
    scene_.set_lights(light_states_);
  }

  bool is_citra_agent(uint64_t agent) const {
    auto it = by_agent_.find(agent);
    return it != by_agent_.end() && vehicles_.at(it->second).citra;
  }

  // Infraction bookkeeping, then citra cars back into SUMO.
  void write_back() {
    scene_.agents(reports_);
    std::vector<std::string> done, abandoned;
    for (const auto& r : reports_) {
      const std::string& id = by_agent_.at(r.id);
      Vehicle& v = vehicles_.at(id);
      if (r.collision && !v.colliding) {
        if (v.citra) {
          st_.citra_collisions++;
          (is_citra_agent(r.collided_with) ? st_.citra_collisions_with_citra : st_.citra_collisions_with_sumo)++;
        } else {
          st_.sumo_collisions++;
          if (is_citra_agent(r.collided_with)) st_.sumo_collisions_with_citra++;
        }
      }
      if (r.off_road && !v.off_road) (v.citra ? st_.citra_off_road : st_.sumo_off_road)++;
      if (r.red_light_violations > v.red_lights)
        (v.citra ? st_.citra_red_lights : st_.sumo_red_lights) += r.red_light_violations - v.red_lights;
      v.colliding = r.collision;
      v.off_road = r.off_road;
      v.red_lights = r.red_light_violations;
      if (!v.citra) continue;

      v.off_road_run = r.off_road ? v.off_road_run + 1 : 0;
      size_t cur = v.wp_base + r.waypoints_reached;  // index in v.wps of the waypoint shown now
      if (cur >= v.wps.size()) {
        done.push_back(id);
        continue;
      }
      if (v.off_road_run > 50) {
        abandoned.push_back(id);
        continue;
      }
      // A waypoint passed within 6 m without coming within 2 m: skip it
      // (re-send the rest), so a car that cut a corner does not turn back.
      if (cur + 1 < v.wps.size()) {
        const citra_point a = v.wps[cur].p, b = v.wps[cur + 1].p;
        const double dx = b.x - a.x, dy = b.y - a.y;
        const double ex = r.state.x - a.x, ey = r.state.y - a.y;
        if (ex * dx + ey * dy > 0 && std::hypot(ex, ey) < 6.0) {
          cur++;
          v.wp_base = cur;
          std::vector<citra_point> pts;
          for (size_t k = cur; k < v.wps.size(); k++) pts.push_back(v.wps[k].p);
          scene_.set_waypoints(r.id, pts);
          st_.waypoints_skipped++;
        }
      }
      if (cur != v.wp_shown) {
        v.wp_shown = cur;
        const double target = std::min(v.max_speed, v.speed_factor * v.wps[cur].speed_limit);
        scene_.set_target_speed(r.id, std::max(0.0, target));
      }
      const citra::sumo::FrontPose f = citra::sumo::front_from_state(r.state, v.length);
      try {
        libsumo::Vehicle::moveToXY(id, "", -1, f.x, f.y, f.angle, 2, kMatchRadius);
      } catch (const libsumo::TraCIException& e) {
        if (opt_.verbose) std::fprintf(stderr, "moveToXY %s: %s\n", id.c_str(), e.what());
        abandoned.push_back(id);
      }
    }
    for (const auto& id : done) {
      st_.citra_reached_end++;
      libsumo::Vehicle::remove(id, libsumo::REMOVE_ARRIVED);
      remove(id);
    }
    for (const auto& id : abandoned) {
      st_.citra_abandoned++;
      libsumo::Vehicle::remove(id, libsumo::REMOVE_VAPORIZED);
      remove(id);
    }
  }

  Options opt_;
  citra::Model model_;
  citra::Map map_;
  citra::Scene scene_;
  std::string citra_info_;
  std::vector<std::pair<std::string, int>> light_links_;
  std::vector<uint32_t> light_states_;
  std::unordered_map<std::string, Vehicle> vehicles_;
  std::unordered_map<uint64_t, std::string> by_agent_;
  std::vector<uint64_t> host_ids_;
  std::vector<citra_agent_state> host_states_;
  std::vector<citra_agent_report> reports_;
  long citra_now_ = 0;
  Stats st_;
};

}  // namespace

int main(int argc, char** argv) {
  const Options opt = parse(argc, argv);
  try {
    const auto t0 = Clock::now();
    CoSim sim(opt);
    sim.run();
    sim.report();
    std::printf("  total wall time       %.2f s (load included)\n", seconds_since(t0));
    return 0;
  } catch (const citra::Error& e) {
    std::fprintf(stderr, "sumo_cosim: citra error: %s\n", e.what());
    return 2;
  } catch (const libsumo::TraCIException& e) {
    std::fprintf(stderr, "sumo_cosim: SUMO error: %s\n", e.what());
    return 3;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "sumo_cosim: %s\n", e.what());
    return 4;
  }
}
