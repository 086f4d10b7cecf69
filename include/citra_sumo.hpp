// citra_sumo.hpp: control-itra inside a SUMO simulation, as a component.
//
// SUMO runs the scenario (net, routes, lights, its own drivers); CoSim takes
// the vehicles you select, drives them with control-itra's model and writes
// them back into SUMO every step, while SUMO's other vehicles are mirrored
// into the model's scene. Nothing here includes a SUMO header: the same API
// is built twice,
//
//   libcitra_sumo.so        over libsumo  (SUMO in this process; -lsumocpp)
//   libcitra_sumo_traci.so  over libtraci (a sumo / sumo-gui server over
//                           TraCI: sumo-gui, attaching to a running server,
//                           running beside other TraCI clients; -ltracicpp)
//
// Link exactly one of them (plus -lcitra); backend() says which one you got.
//
//   citra::sumo::start({"-c", "scenario.sumocfg"});   // or connect(port), or your own load
//   citra::sumo::Options opt;
//   opt.select.vclasses = {"passenger"};               // who control-itra drives
//   opt.select.share = 0.5;
//   citra::sumo::CoSim cosim(opt);                     // attaches to the loaded simulation
//   while (citra::sumo::min_expected_vehicles() > 0) cosim.step();
//   citra::sumo::close();
//
// What CoSim does, and the choices it makes where SUMO and the model differ,
// are in docs/sumo.md. In short:
//   - selection: `<param key="citra.control" value="true|false"/>` on the
//     vehicle (or its vType) decides first; otherwise vClass, vType, id
//     regex, region, time window, share and your predicate must all agree;
//   - step length: SUMO's step must be a whole multiple of the model's dt
//     (0.1 s); k > 1 runs k model steps per SUMO step, anything else throws;
//   - hand-back: a car is given back to SUMO (never deleted) on request, after
//     `off_road_hand_back_s` off road, when SUMO cannot place it, at a stop
//     (retaken after it), and at the end of its route (SUMO does the arrival);
//   - reroutes by SUMO (devices, rerouters, your TraCI calls) re-plan the
//     waypoints; stops end them;
//   - lights: SUMO's link states as the model's light states; minor green
//     ('g', must yield) per Options::minor_green;
//   - SUMO shows who drove: parameter `citra.controlled` ("1" while driven,
//     "0" after hand-back, with `citra.handBack` = the reason) and a colour.
//
// Errors: citra::Error (control-itra) and std::runtime_error (SUMO's
// TraCIException derives from it) propagate out of every call.
// Thread safety: one CoSim per SUMO connection, used by one thread.
#ifndef CITRA_SUMO_HPP
#define CITRA_SUMO_HPP

#include <array>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "citra.hpp"

namespace citra {
namespace sumo {

/// "libsumo" or "libtraci": the backend this library was built over.
const char* backend();

/// Starts SUMO with command-line `args` (no program name): libsumo loads it
/// in-process; libtraci runs `sumo_binary` (default: $SUMO_HOME/bin/sumo,
/// else `sumo` on PATH; pass "sumo-gui" for the GUI) and connects to it.
void start(const std::vector<std::string>& args, const std::string& sumo_binary = "");
/// libtraci: connects to a SUMO server already running with --remote-port
/// `port` (and, with several clients, --num-clients N; `order` is this
/// client's place). libsumo: throws (it has no server to attach to).
void connect(int port, const std::string& host = "localhost", int order = 0);
/// sumo-gui (libtraci with start(args, "sumo-gui")): saves view `view` to
/// `file` (.png) at the end of the current step; throws without a GUI.
void screenshot(const std::string& file, const std::string& view = "View #0");
/// Closes the simulation (libsumo) or the connection (libtraci).
void close();
/// SUMO's clock, seconds.
double time();
/// Vehicles SUMO still has or expects (0: the scenario is over).
int min_expected_vehicles();

/// What a selection predicate sees of a vehicle SUMO has just inserted.
struct VehicleInfo {
  std::string id, vtype, vclass;
  double x = 0, y = 0;  ///< front bumper, network coordinates
  double length = 0, width = 0;
  double time = 0;      ///< SUMO time when it is offered
};

/// Which vehicles control-itra drives. A vehicle is offered once, when
/// SUMO inserts it (and again after a stop it was handed back for).
struct Selection {
  /// vClasses to take; empty: any. Default: passenger cars only (the
  /// model was trained on cars; buses, trucks and bicycles stay SUMO's).
  std::vector<std::string> vclasses{"passenger"};
  /// vType ids to take; empty: any.
  std::vector<std::string> vtypes;
  /// ECMAScript regex the whole id must match; empty: any.
  std::string id_regex;
  /// Region (front bumper at insertion) to take vehicles in; off unless set.
  bool use_region = false;
  double min_x = 0, min_y = 0, max_x = 0, max_y = 0;
  /// Insertion-time window, SUMO seconds.
  double begin = 0, end = std::numeric_limits<double>::infinity();
  /// Fraction of the vehicles that pass the tests above, by a stable hash of
  /// (id, seed): the same vehicles on every run and platform.
  double share = 1.0;
  /// At most this many driven at once (-1: no limit).
  long max_controlled = -1;
  /// Last word for vehicles that passed everything else (may be empty).
  std::function<bool(const VehicleInfo&)> predicate;
  /// Honour `<param key="citra.control" value="true|1|false|0"/>` on the
  /// vehicle or, when it has none, on its vType: true takes it whatever the
  /// tests above say (max_controlled still holds), false never.
  bool use_param = true;
};

/// How SUMO's minor green ('g': go, but yield to the major stream) reaches
/// the model, which knows red, yellow and green only.
enum class MinorGreen {
  green,   ///< as green (default: what the model's training data showed)
  yellow,  ///< as yellow: the model approaches with caution
  red,     ///< as red: the model stops before the junction
};

/// What a driven car is told of its speed (the model's target-speed control).
enum class TargetSpeed {
  /// None: the model picks its speed from what it sees, as SUMO's cars in its
  /// training data did (default). On the grid this halves the red lights run
  /// and the collisions of lane_limit (docs/sumo.md, "Target speeds").
  none,
  /// The lane's speed limit times the vehicle's speedFactor (at most its
  /// maxSpeed), from each waypoint on. A target speed is one the model follows
  /// over red lights and the car ahead more often than SUMO's drivers would.
  lane_limit,
};

/// Why a car went back to SUMO.
enum class HandBack {
  requested,    ///< CoSim::hand_back
  off_road,     ///< off road longer than Options::off_road_hand_back_s
  unplaceable,  ///< SUMO's moveToXY could not place it (no lane near)
  stop,         ///< it reached a stop of its route: SUMO does the stop
  route_end,    ///< it reached its last waypoint: SUMO does the arrival
};
/// "requested", "off_road", ... (the value of the `citra.handBack` parameter).
const char* to_string(HandBack r);

struct Options {
  /// ONNX model file; empty: the model embedded in libcitra.
  std::string model;
  /// Seed of the model's sampling and of Selection::share.
  uint64_t seed = 1;
  /// The .net.xml(.gz) control-itra loads as its map; empty: SUMO's
  /// `net-file` option (relative paths resolved against the .sumocfg's
  /// folder, as SUMO does).
  std::string net_file;
  Selection select;
  /// Waypoints along a driven car's route, metres apart.
  double waypoint_spacing = 8.0;
  /// A waypoint passed within this distance (but not reached) is skipped,
  /// so a car that cut a corner does not turn back.
  double waypoint_skip_radius = 6.0;
  /// Off road this long (seconds) -> handed back; <= 0: never.
  double off_road_hand_back_s = 5.0;
  /// moveToXY's lane search radius, metres; no lane nearer: handed back.
  double match_radius = 15.0;
  MinorGreen minor_green = MinorGreen::green;
  TargetSpeed target_speed = TargetSpeed::none;
  /// Scale of the model's latent noise (citra_scene_set_latent_scale): 1, the model as trained; 0, the
  /// prior's mean for every car (no variety between cars). Must lie in [0, 4].
  double latent_scale = 1.0;
  /// Re-take a car handed back at a stop once SUMO has done the stop.
  bool retake_after_stop = true;
  /// Set `citra.controlled` / `citra.handBack` and the colour in SUMO.
  bool mark = true;
  /// RGBA of driven cars (the original colour comes back at hand-back).
  std::array<uint8_t, 4> color{{255, 0, 255, 255}};
};

/// What happened so far (events as control-itra's checks see them).
struct Stats {
  long citra_vehicles = 0, sumo_vehicles = 0;  ///< taken by control-itra / left to SUMO (at insertion)
  long citra_collisions = 0, sumo_collisions = 0;  ///< a box starts to overlap another, by who drove it
  long citra_collisions_with_citra = 0, citra_collisions_with_sumo = 0, sumo_collisions_with_citra = 0;
  long citra_off_road = 0, sumo_off_road = 0;
  long citra_red_lights = 0, sumo_red_lights = 0;
  long citra_reached_end = 0;  ///< driven cars that reached their route's last waypoint
  long sumo_arrived = 0;       ///< SUMO-driven cars that arrived (handed-back ones included)
  long handed_back = 0;        ///< every hand-back, whatever the reason
  long handed_back_off_road = 0, handed_back_unplaceable = 0, handed_back_requested = 0, handed_back_stop = 0;
  long retaken = 0;            ///< taken again after a stop
  long removed_by_sumo = 0;    ///< driven cars SUMO removed (teleport, arrival, a TraCI remove)
  long rerouted = 0;           ///< driven cars whose route SUMO changed: waypoints re-planned
  long missed_turns = 0;       ///< driven cars found off their planned edges, re-routed from there to their destination
  long waypoints_skipped = 0;
  /// Stops a handed-back car came to too fast to brake for by SUMO's rule
  /// (position + brake gap before the stop), dropped so SUMO does not end the run.
  long stops_dropped = 0;
  long steps = 0, model_steps = 0, max_agents = 0;
  double agent_steps = 0;
  long sumo_teleports = 0;           ///< Simulation::getStartingTeleportNumber, summed
  long sumo_collisions_reported = 0; ///< SUMO's collisions (Simulation::getCollisions): pairs that begin to collide
  double t_sumo = 0, t_mirror = 0, t_model = 0, t_write_back = 0;  ///< seconds, summed
};

/// control-itra in a loaded SUMO simulation.
class CoSim {
 public:
  /// Attaches to the simulation SUMO has loaded (start, connect, or your own
  /// Simulation::load / start). Throws when SUMO's step length does not fit
  /// the model's dt, or when the net or model cannot be loaded.
  explicit CoSim(Options opt);
  ~CoSim();
  CoSim(const CoSim&) = delete;
  CoSim& operator=(const CoSim&) = delete;

  /// One SUMO step (Simulation::step) and then update().
  void step();
  /// For hosts that step SUMO themselves: call after each SUMO step. New and
  /// gone vehicles, mirrored states and lights, the model's step(s), driven
  /// cars written back (moveToXY; SUMO applies it at its next step).
  void update();

  /// Takes vehicle `id` now (whatever the selection says). False when SUMO
  /// has no such vehicle, it is driven already, or it has no route to follow.
  bool take(const std::string& id);
  /// Gives vehicle `id` back to SUMO now; false when it is not driven.
  bool hand_back(const std::string& id);
  /// Gives every driven car back (before detaching from a simulation that
  /// goes on: the destructor does not touch SUMO, which may be closed).
  void hand_back_all();
  bool is_driven(const std::string& id) const;
  std::vector<std::string> driven() const;
  /// Called at every hand-back (after SUMO has the car again).
  void on_hand_back(std::function<void(const std::string& id, HandBack why)> f);

  const Stats& stats() const;
  /// SUMO's step length and the model steps run per SUMO step.
  double step_length() const;
  int substeps() const;
  /// The model's variant name (citra::Model::variant).
  std::string model_variant() const;
  /// The map and scene (read them, render them: Scene::write_png).
  const citra::Map& map() const;
  const citra::Scene& scene() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace sumo
}  // namespace citra

#endif  // CITRA_SUMO_HPP
