// test_component.cpp: the citra_sumo component (include/citra_sumo.hpp) in a
// real SUMO run, one case per process (libsumo loads one simulation per
// process at a time):
//
//   test_component grid DIR          the signalised grid: selection, marking, counts
//   test_component unsignalised DIR  a netgenerate spider net with priority junctions
//   test_component handback DIR      hand-back on request: SUMO drives the car to its arrival
//   test_component reroute DIR       a driven car's target changed by TraCI; a stop added
//   test_component select DIR        vType / vClass / id regex / citra.control param / predicate
//   test_component steplength DIR    0.15 s refused with a clear error, 0.2 s sub-stepped (latent scale 0.5)
//   test_component sumocfg DIR       a .sumocfg alone, naming a gzipped net
//   test_component traci DIR PORT    (libtraci build) attach to a sumo server on loopback
//
// DIR holds the scenario files that tests/sumo/make_grid.sh and
// make_unsignalised.sh write. Fails (exit 1) on the first broken check.
#ifdef CITRA_SUMO_LIBTRACI
#include <libsumo/libtraci.h>
namespace S = libtraci;
#else
#include <libsumo/libsumo.h>
namespace S = libsumo;
#endif

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <set>
#include <string>
#include <vector>

#include "citra_sumo.hpp"

namespace {

int failures = 0;
#define CHECK(cond)                                                                  \
  do {                                                                               \
    if (!(cond)) {                                                                   \
      std::fprintf(stderr, "%s:%d: check failed: %s\n", __FILE__, __LINE__, #cond); \
      failures++;                                                                    \
    }                                                                                \
  } while (0)

std::vector<std::string> base_args(const std::string& net, const std::string& routes, const char* step = "0.1") {
  return {"-n", net, "-r", routes, "--step-length", step, "--seed", "1", "--no-step-log", "true", "--no-warnings",
          "true", "--collision.action", "warn", "--collision.check-junctions", "true"};
}

void print_stats(const char* name, const citra::sumo::Stats& s) {
  std::printf(
      "%s: steps %ld, control-itra %ld / SUMO %ld vehicles; collisions citra %ld (with citra %ld, with SUMO %ld), "
      "SUMO-driven %ld; SUMO-detected %ld; off-road citra %ld; red lights citra %ld; reached end %ld; "
      "hand-backs %ld (off road %ld, unplaceable %ld, stop %ld, requested %ld), retaken %ld, rerouted %ld, missed turns %ld; "
      "stops dropped %ld; teleports %ld\n",
      name, s.steps, s.citra_vehicles, s.sumo_vehicles, s.citra_collisions, s.citra_collisions_with_citra,
      s.citra_collisions_with_sumo, s.sumo_collisions, s.sumo_collisions_reported, s.citra_off_road,
      s.citra_red_lights, s.citra_reached_end, s.handed_back, s.handed_back_off_road, s.handed_back_unplaceable,
      s.handed_back_stop, s.handed_back_requested, s.retaken, s.rerouted, s.missed_turns, s.stops_dropped,
      s.sumo_teleports);
}

// Every driven car is marked in SUMO; no SUMO-driven car is.
void check_marks(const citra::sumo::CoSim& sim) {
  const auto driven = sim.driven();
  const std::set<std::string> d(driven.begin(), driven.end());
  for (const auto& id : S::Vehicle::getIDList()) {
    const std::string p = S::Vehicle::getParameter(id, "citra.controlled");
    if (d.count(id)) {
      CHECK(p == "1");
      const auto c = S::Vehicle::getColor(id);
      CHECK(c.r == 255 && c.g == 0 && c.b == 255);
      CHECK(S::Vehicle::getSpeedMode(id) == 0);
    } else {
      CHECK(p != "1");
    }
  }
}

// How many agents of the scene have a target speed now.
long with_target_speed(const citra::sumo::CoSim& sim) {
  std::vector<citra_agent_report> r;
  sim.scene().agents(r);
  return std::count_if(r.begin(), r.end(), [](const citra_agent_report& a) { return a.has_target_speed; });
}

int run_grid(const std::string& dir, bool unsignalised, citra::sumo::Stats* out = nullptr,
             citra::sumo::TargetSpeed target_speed = citra::sumo::TargetSpeed::none) {
  const std::string net = dir + (unsignalised ? "/spider.net.xml" : "/grid.net.xml");
  const std::string rou = dir + (unsignalised ? "/spider.rou.xml" : "/grid.rou.xml");
  citra::sumo::start(base_args(net, rou));
  citra::sumo::Options opt;
  opt.select.share = unsignalised ? 1.0 : 0.5;
  opt.target_speed = target_speed;
  citra::sumo::CoSim sim(opt);
  CHECK(sim.step_length() == 0.1 || std::abs(sim.step_length() - 0.1) < 1e-9);
  CHECK(sim.substeps() == 1);
  CHECK(sim.map().light_count() > 0 || unsignalised);
  long max_driven = 0, max_targets = 0;
  for (int step = 0; step < 1200 && citra::sumo::min_expected_vehicles() > 0; step++) {
    sim.step();
    max_driven = std::max<long>(max_driven, long(sim.driven().size()));
    max_targets = std::max(max_targets, with_target_speed(sim));
    CHECK(max_targets <= max_driven);  // SUMO's cars never get one
    if (step % 50 == 0) check_marks(sim);
  }
  const auto& s = sim.stats();
  if (out) *out = s;
  print_stats(unsignalised ? "unsignalised" : "grid", s);
  // TargetSpeed::none (the default) tells no car a speed; lane_limit tells every driven one.
  if (target_speed == citra::sumo::TargetSpeed::none) CHECK(max_targets == 0);
  else CHECK(max_targets == max_driven);
  CHECK(s.citra_vehicles > 5);
  CHECK(max_driven > 0);
  CHECK(s.steps > 100 && s.model_steps == s.steps);
  CHECK(s.citra_reached_end > 0);
  CHECK(s.removed_by_sumo == 0);  // nobody is deleted: arrivals go through SUMO
  if (!unsignalised) CHECK(s.sumo_vehicles > 5);
  // Detaching: every driven car back to SUMO, unmarked.
  const auto left = sim.driven();
  sim.hand_back_all();
  CHECK(sim.driven().empty());
  for (const auto& id : left) CHECK(S::Vehicle::getParameter(id, "citra.controlled") == "0");
  citra::sumo::close();
  return failures ? 1 : 0;
}

int run_handback(const std::string& dir) {
  citra::sumo::start(base_args(dir + "/grid.net.xml", dir + "/grid.rou.xml"));
  citra::sumo::Options opt;
  opt.select.share = 0;  // nobody by selection: the test takes one car itself
  citra::sumo::CoSim sim(opt);
  std::vector<std::pair<std::string, citra::sumo::HandBack>> calls;
  sim.on_hand_back([&](const std::string& id, citra::sumo::HandBack why) { calls.push_back({id, why}); });
  std::string car;
  for (int step = 0; step < 50 && car.empty(); step++) {
    sim.step();
    for (const auto& id : S::Vehicle::getIDList())
      if (S::Vehicle::getLanePosition(id) > 5 && S::Vehicle::getLaneID(id)[0] != ':') {
        car = id;
        break;
      }
  }
  CHECK(!car.empty());
  if (car.empty()) return 1;
  const auto color0 = S::Vehicle::getColor(car);
  const int mode0 = S::Vehicle::getSpeedMode(car);
  CHECK(sim.take(car));
  CHECK(!sim.take(car));  // already driven
  CHECK(sim.is_driven(car));
  CHECK(S::Vehicle::getParameter(car, "citra.controlled") == "1");
  for (int i = 0; i < 40; i++) sim.step();
  CHECK(sim.is_driven(car));
  const double x_driven = S::Vehicle::getDistance(car);
  CHECK(x_driven > 5);
  CHECK(sim.hand_back(car));
  CHECK(!sim.hand_back(car));
  CHECK(!sim.is_driven(car));
  CHECK(calls.size() == 1 && calls[0].first == car && calls[0].second == citra::sumo::HandBack::requested);
  CHECK(S::Vehicle::getParameter(car, "citra.controlled") == "0");
  CHECK(S::Vehicle::getParameter(car, "citra.handBack") == "requested");
  CHECK(S::Vehicle::getSpeedMode(car) == mode0);
  const auto c = S::Vehicle::getColor(car);
  CHECK(c.r == color0.r && c.g == color0.g && c.b == color0.b);
  // SUMO drives it from here, to its arrival.
  bool arrived = false;
  for (int i = 0; i < 3000 && !arrived; i++) {
    sim.step();
    for (const auto& a : S::Simulation::getArrivedIDList()) arrived |= a == car;
  }
  CHECK(arrived);
  print_stats("handback", sim.stats());
  CHECK(sim.stats().handed_back_requested == 1);
  CHECK(sim.stats().removed_by_sumo == 0);
  citra::sumo::close();
  return failures ? 1 : 0;
}

int run_reroute(const std::string& dir) {
  citra::sumo::start(base_args(dir + "/grid.net.xml", dir + "/grid.rou.xml"));
  citra::sumo::Options opt;
  opt.select.share = 1;
  citra::sumo::CoSim sim(opt);
  // A driven car on the first edge of its route: send it elsewhere.
  std::string car, target;
  for (int step = 0; step < 100 && car.empty(); step++) {
    sim.step();
    for (const auto& id : sim.driven()) {
      const auto r = S::Vehicle::getRoute(id);
      if (r.size() >= 4 && S::Vehicle::getRoadID(id) == r[0] && S::Vehicle::getLanePosition(id) > 3) {
        // Any fringe edge (ends in a dead end) other than its destination.
        for (const auto& e : S::Edge::getIDList())
          if (e[0] != ':' && e != r.back() && (e.find("left") != std::string::npos || e.find("top") != std::string::npos) &&
              e.rfind("left", 0) != 0 && e.rfind("top", 0) != 0) {
            try {
              S::Vehicle::changeTarget(id, e);
              car = id;
              target = e;
            } catch (const std::exception&) {
            }
            if (!car.empty()) break;
          }
      }
      if (!car.empty()) break;
    }
  }
  CHECK(!car.empty());
  if (car.empty()) return 1;
  const long rerouted0 = sim.stats().rerouted;
  std::string stop_car;
  sim.on_hand_back([&](const std::string& id, citra::sumo::HandBack why) {
    if (id == car || id == stop_car)
      std::printf("reroute: %s handed back (%s) at %.1f s on %s\n", id.c_str(), citra::sumo::to_string(why),
                  citra::sumo::time(), S::Vehicle::getLaneID(id).c_str());
  });
  sim.step();
  CHECK(sim.stats().rerouted == rerouted0 + 1);
  CHECK(sim.is_driven(car));
  // A stop on its new route's last edge: it is handed back there, SUMO stops it, then it is retaken.
  const auto r = S::Vehicle::getRoute(car);
  CHECK(r.back() == target);
  // Another driven car with 3 edges to go: a stop 3 s long on the third.
  bool arrived = false, stopped = false;
  for (int step = 0; step < 300 && stop_car.empty(); step++) {
    for (const auto& id : sim.driven()) {
      if (id == car) continue;
      const auto rr = S::Vehicle::getRoute(id);
      const int idx = S::Vehicle::getRouteIndex(id);
      if (idx >= 0 && int(rr.size()) >= idx + 3 && S::Lane::getLength(rr[idx + 2] + "_0") > 40) {
        try {
          S::Vehicle::setStop(id, rr[idx + 2], 30.0, 0, 3.0);
          stop_car = id;
          break;
        } catch (const std::exception& ex) {
          std::fprintf(stderr, "setStop %s: %s\n", id.c_str(), ex.what());
        }
      }
    }
    sim.step();
    for (const auto& a : S::Simulation::getArrivedIDList()) arrived |= a == car;
  }
  CHECK(!stop_car.empty());
  bool stop_car_gone = false;
  for (int i = 0; i < 3000 && !(arrived && stop_car_gone); i++) {
    sim.step();
    const auto ids = S::Vehicle::getIDList();
    stop_car_gone = std::find(ids.begin(), ids.end(), stop_car) == ids.end();
    if (!stop_car_gone && !sim.is_driven(stop_car) && (S::Vehicle::getStopState(stop_car) & 1)) stopped = true;
    for (const auto& a : S::Simulation::getArrivedIDList()) arrived |= a == car;
  }
  print_stats("reroute", sim.stats());
  std::printf("reroute: %s to %s, stop car %s\n", car.c_str(), target.c_str(), stop_car.c_str());
  CHECK(arrived);
  CHECK(stopped);
  CHECK(sim.stats().stops_dropped == 0);  // handed back in time for SUMO to brake for the stop
  CHECK(sim.stats().handed_back_stop >= 1);
  CHECK(sim.stats().retaken >= 1);
  citra::sumo::close();
  return failures ? 1 : 0;
}

// Routes of several kinds beside the grid's: who is taken follows Selection.
int run_select(const std::string& dir) {
  const std::string rou = dir + "/select.rou.xml";
  {
    std::ofstream f(rou);
    f << "<routes>\n"
         "  <vType id=\"car\" vClass=\"passenger\"/>\n"
         "  <vType id=\"van\" vClass=\"delivery\" length=\"6.5\" width=\"2.1\"/>\n"
         "  <vType id=\"bus\" vClass=\"bus\" length=\"12\" width=\"2.5\"/>\n"
         "  <vType id=\"nocar\" vClass=\"passenger\"><param key=\"citra.control\" value=\"false\"/></vType>\n"
         "  <route id=\"r\" edges=\"left1A1 A1B1 B1C1 C1right1\"/>\n"
         "  <vehicle id=\"car_a\" type=\"car\" route=\"r\" depart=\"0\" departLane=\"best\"/>\n"
         "  <vehicle id=\"car_b\" type=\"car\" route=\"r\" depart=\"3\" departLane=\"best\"/>\n"
         "  <vehicle id=\"van_a\" type=\"van\" route=\"r\" depart=\"6\" departLane=\"best\"/>\n"
         "  <vehicle id=\"bus_a\" type=\"bus\" route=\"r\" depart=\"9\" departLane=\"best\"/>\n"
         "  <vehicle id=\"bus_b\" type=\"bus\" route=\"r\" depart=\"12\" departLane=\"best\">\n"
         "    <param key=\"citra.control\" value=\"true\"/>\n"
         "  </vehicle>\n"
         "  <vehicle id=\"nocar_a\" type=\"nocar\" route=\"r\" depart=\"15\" departLane=\"best\"/>\n"
         "  <vehicle id=\"car_c\" type=\"car\" route=\"r\" depart=\"18\" departLane=\"best\"/>\n"
         "</routes>\n";
  }
  citra::sumo::start(base_args(dir + "/grid.net.xml", rou));
  citra::sumo::Options opt;
  opt.select.vclasses = {"passenger", "delivery"};
  opt.select.id_regex = "(car|van|nocar)_.*";
  std::vector<std::string> asked;
  opt.select.predicate = [&](const citra::sumo::VehicleInfo& v) {
    asked.push_back(v.id);
    return v.id != "car_c";
  };
  citra::sumo::CoSim sim(opt);
  std::set<std::string> taken;
  double van_len = 0;
  for (int step = 0; step < 400; step++) {
    sim.step();
    for (const auto& id : sim.driven()) {
      taken.insert(id);
      if (id == "van_a") van_len = S::Vehicle::getLength(id);
    }
  }
  std::string t;
  for (const auto& id : taken) t += id + " ";
  std::printf("select: taken %s\n", t.c_str());
  CHECK(taken.count("car_a") && taken.count("car_b") && taken.count("van_a"));
  CHECK(taken.count("bus_b"));     // its citra.control param wins over vClass and regex
  CHECK(!taken.count("bus_a"));    // vClass bus
  CHECK(!taken.count("nocar_a"));  // its vType's citra.control=false
  CHECK(!taken.count("car_c"));    // the predicate said no
  CHECK(van_len == 6.5);
  // The predicate is asked only about vehicles that passed the other tests.
  const std::set<std::string> a(asked.begin(), asked.end());
  CHECK(a == std::set<std::string>({"car_a", "car_b", "van_a", "car_c"}));
  citra::sumo::close();
  return failures ? 1 : 0;
}

int run_steplength(const std::string& dir) {
  citra::sumo::start(base_args(dir + "/grid.net.xml", dir + "/grid.rou.xml", "0.15"));
  bool refused = false;
  try {
    citra::sumo::CoSim sim(citra::sumo::Options{});
  } catch (const std::runtime_error& e) {
    refused = std::string(e.what()).find("step length is 0.15 s") != std::string::npos;
    std::printf("steplength: 0.15 s refused: %s\n", e.what());
  }
  CHECK(refused);
  citra::sumo::close();
  citra::sumo::start(base_args(dir + "/grid.net.xml", dir + "/grid.rou.xml", "0.2"));
  citra::sumo::Options opt;
  opt.select.share = 0.5;
  opt.latent_scale = 9.0;  // outside [0, 4]: the library's own message, before any car is taken
  bool scale_refused = false;
  try {
    citra::sumo::CoSim bad(opt);
  } catch (const std::runtime_error& e) {
    scale_refused = std::string(e.what()).find("latent scale 9 is outside") != std::string::npos;
    std::printf("steplength: latent scale 9 refused: %s\n", e.what());
  }
  CHECK(scale_refused);
  opt.latent_scale = 0.5;
  citra::sumo::CoSim sim(opt);
  CHECK(sim.scene().latent_scale() == 0.5);
  CHECK(sim.substeps() == 2);
  for (int i = 0; i < 600; i++) sim.step();
  print_stats("steplength 0.2", sim.stats());
  CHECK(sim.stats().model_steps == 2 * sim.stats().steps);
  CHECK(sim.stats().citra_vehicles > 5 && sim.stats().citra_reached_end > 0);
  citra::sumo::close();
  return failures ? 1 : 0;
}

// A .sumocfg alone (no net given to the component), naming a gzipped net.
int run_sumocfg(const std::string& dir) {
  const std::string cfg = dir + "/gz/grid.sumocfg";
  citra::sumo::start({"-c", cfg, "--no-step-log", "true", "--no-warnings", "true"});
  citra::sumo::Options opt;
  opt.select.share = 0.5;
  citra::sumo::CoSim sim(opt);
  for (int i = 0; i < 300; i++) sim.step();
  print_stats("sumocfg+gz", sim.stats());
  CHECK(sim.map().light_count() > 0);
  CHECK(sim.stats().citra_vehicles > 0);
  citra::sumo::close();
  return failures ? 1 : 0;
}

int run_traci(int port) {
  citra::sumo::connect(port);
  CHECK(std::string(citra::sumo::backend()) == "libtraci");
  citra::sumo::Options opt;
  opt.select.share = 0.5;
  citra::sumo::CoSim sim(opt);
  long max_driven = 0;
  for (int i = 0; i < 600 && citra::sumo::min_expected_vehicles() > 0; i++) {
    sim.step();
    max_driven = std::max<long>(max_driven, long(sim.driven().size()));
    if (i % 100 == 0) check_marks(sim);
  }
  print_stats("traci", sim.stats());
  CHECK(max_driven > 0 && sim.stats().citra_reached_end > 0);
  citra::sumo::close();
  return failures ? 1 : 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: test_component CASE DIR [PORT]\n");
    return 2;
  }
  const std::string c = argv[1], dir = argv[2];
  try {
    int rc = 2;
    if (c == "grid") {
      citra::sumo::Stats a, t;
      rc = run_grid(dir, false, &a);
      rc |= run_grid(dir, false, &t, citra::sumo::TargetSpeed::lane_limit);
      std::printf("grid: red lights run %ld (target speeds: none) / %ld (lane limit)\n", a.citra_red_lights, t.citra_red_lights);
      rc |= failures ? 1 : 0;
    }
    else if (c == "unsignalised") rc = run_grid(dir, true);
    else if (c == "handback") rc = run_handback(dir);
    else if (c == "reroute") rc = run_reroute(dir);
    else if (c == "select") rc = run_select(dir);
    else if (c == "steplength") rc = run_steplength(dir);
    else if (c == "sumocfg") rc = run_sumocfg(dir);
    else if (c == "traci" && argc > 3) rc = run_traci(std::atoi(argv[3]));
    else std::fprintf(stderr, "unknown case %s\n", c.c_str());
    std::printf("test_component %s (%s): %s\n", c.c_str(), citra::sumo::backend(), rc == 0 ? "OK" : "FAILED");
    return rc;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "test_component %s: %s\n", c.c_str(), e.what());
    return 1;
  }
}
