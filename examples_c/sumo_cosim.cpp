// sumo_cosim.cpp: SUMO and control-itra driving one road network together,
// a thin program over the citra_sumo component (include/citra_sumo.hpp,
// sumo/; docs/sumo.md). It starts SUMO, attaches a citra::sumo::CoSim,
// steps, and prints a report; everything SUMO-specific is the component's.
//
// Built against libcitra_sumo (libsumo, SUMO in-process) it is `sumo_cosim`;
// against libcitra_sumo_traci (libtraci) it is `sumo_cosim_traci`, which can
// also run sumo-gui (--gui) or attach to a running server (--port).
//
// Exit status: 0 on a completed run (collisions and off-road events are
// reported, not failures), 2 on a citra error, 3 on a SUMO error, 4 otherwise.
//
//   usage: sumo_cosim (--sumocfg C.sumocfg | --net N.net.xml[.gz] --routes R.rou.xml | --port P [--order K])
//                     [--model FILE.onnx] [--share 0.5] [--steps 1200] [--seed 1] [--spacing 8]
//                     [--vclass C]... [--vtype T]... [--id-regex RE] [--minor-green green|yellow|red]
//                     [--target-speed none|lane-limit] [--latent-scale 1]
//                     [--step-length 0.1|S|keep] [--gui] [--screenshot STEP:FILE.png] [--png out.png] [--png-every K] [--max-citra N]
//                     [--sumo-log FILE] [--sumo-arg ARG]... [--verbose]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "citra_sumo.hpp"

namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

struct Args {
  std::string net, routes, sumocfg, png, model, sumo_log, id_regex, minor_green = "green", step_length = "0.1",
              target_speed = "none";
  double latent_scale = 1.0;
  std::vector<std::string> sumo_args, vclasses, vtypes;
  double share = 0.5;
  long steps = 1200;
  uint64_t seed = 1;
  double spacing = 8.0;
  long png_every = 0;
  long max_citra = -1;
  long screenshot_step = -1;  // --screenshot STEP:FILE (sumo-gui)
  std::string screenshot_file;
  int port = 0, order = 0;
  bool gui = false, verbose = false;
};

[[noreturn]] void usage(const char* msg) {
  std::fprintf(stderr,
               "sumo_cosim: %s\nusage: sumo_cosim (--sumocfg C.sumocfg | --net N.net.xml[.gz] --routes R.rou.xml | --port P [--order K])\n"
               "  [--model FILE.onnx] [--share F] [--steps N] [--seed S] [--spacing M] [--vclass C]... [--vtype T]...\n"
               "  [--id-regex RE] [--minor-green green|yellow|red] [--target-speed none|lane-limit] [--step-length S|keep]\n"
               "  [--latent-scale S]\n"
               "  [--gui] [--screenshot STEP:FILE]\n"
               "  [--png P] [--png-every K]\n"
               "  [--max-citra N] [--sumo-log FILE] [--sumo-arg ARG]... [--verbose]\n",
               msg);
  std::exit(4);
}

Args parse(int argc, char** argv) {
  Args o;
  for (int i = 1; i < argc; i++) {
    std::string a = argv[i];
    auto val = [&]() -> std::string {
      if (i + 1 >= argc) usage(("missing value for " + a).c_str());
      return argv[++i];
    };
    if (a == "--net") o.net = val();
    else if (a == "--routes") o.routes = val();
    else if (a == "--sumocfg") o.sumocfg = val();
    else if (a == "--port") o.port = std::atoi(val().c_str());
    else if (a == "--order") o.order = std::atoi(val().c_str());
    else if (a == "--model") o.model = val();
    else if (a == "--share") o.share = std::atof(val().c_str());
    else if (a == "--steps") o.steps = std::atol(val().c_str());
    else if (a == "--seed") o.seed = std::strtoull(val().c_str(), nullptr, 10);
    else if (a == "--spacing") o.spacing = std::atof(val().c_str());
    else if (a == "--vclass") o.vclasses.push_back(val());
    else if (a == "--vtype") o.vtypes.push_back(val());
    else if (a == "--id-regex") o.id_regex = val();
    else if (a == "--minor-green") o.minor_green = val();
    else if (a == "--target-speed") o.target_speed = val();
    else if (a == "--latent-scale") o.latent_scale = std::atof(val().c_str());
    else if (a == "--step-length") o.step_length = val();
    else if (a == "--gui") o.gui = true;
    else if (a == "--screenshot") {
      const std::string v = val();
      const size_t c = v.find(':');
      if (c == std::string::npos) usage("--screenshot takes STEP:FILE.png");
      o.screenshot_step = std::atol(v.substr(0, c).c_str());
      o.screenshot_file = v.substr(c + 1);
    }
    else if (a == "--png") o.png = val();
    else if (a == "--png-every") o.png_every = std::atol(val().c_str());
    else if (a == "--max-citra") o.max_citra = std::atol(val().c_str());
    else if (a == "--sumo-log") o.sumo_log = val();
    else if (a == "--sumo-arg") o.sumo_args.push_back(val());
    else if (a == "--verbose") o.verbose = true;
    else usage(("unknown argument " + a).c_str());
  }
  if (o.port == 0 && o.sumocfg.empty() && (o.net.empty() || o.routes.empty()))
    usage("--sumocfg, or --net and --routes, or --port are required");
  if (!(o.share >= 0 && o.share <= 1)) usage("--share must be in [0, 1]");
  if (!(o.spacing >= 2)) usage("--spacing must be >= 2 m");
  if (o.minor_green != "green" && o.minor_green != "yellow" && o.minor_green != "red")
    usage("--minor-green must be green, yellow or red");
  if (o.target_speed != "none" && o.target_speed != "lane-limit") usage("--target-speed must be none or lane-limit");
  if (!(o.latent_scale >= 0 && o.latent_scale <= 4)) usage("--latent-scale must be in [0, 4]");
  return o;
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

void start_sumo(const Args& o) {
  if (o.port > 0) {
    citra::sumo::connect(o.port, "localhost", o.order);
    return;
  }
  std::vector<std::string> args;  // no program name
  if (!o.sumocfg.empty()) args.insert(args.end(), {"-c", o.sumocfg});
  if (!o.net.empty()) args.insert(args.end(), {"-n", o.net});
  if (!o.routes.empty()) args.insert(args.end(), {"-r", o.routes});
  // The model's 10 Hz unless told otherwise (the component refuses a step
  // that is not a whole multiple of 0.1 s); given on the command line, it
  // wins over the .sumocfg's. Collisions are counted, nobody is removed.
  // `--step-length keep`: the scenario's own (0.2 s, 0.5 s: sub-stepped; others refused).
  if (o.step_length != "keep") args.insert(args.end(), {"--step-length", o.step_length});
  args.insert(args.end(), {"--seed", std::to_string(o.seed), "--no-step-log", "true", "--collision.action", "warn"});
  if (!o.sumo_log.empty()) args.insert(args.end(), {"--error-log", o.sumo_log});  // SUMO's warnings, kept
  else if (!o.verbose) args.insert(args.end(), {"--no-warnings", "true"});
  if (o.gui) args.insert(args.end(), {"--start", "true", "--quit-on-end", "true"});
  args.insert(args.end(), o.sumo_args.begin(), o.sumo_args.end());
  citra::sumo::start(args, o.gui ? "sumo-gui" : "");
}

void write_png(const citra::sumo::CoSim& sim, const std::string& path) {
  const citra_bounds b = sim.map().bounds();
  const double w = b.max_x - b.min_x + 20, h = b.max_y - b.min_y + 20;
  const double mpp = std::max({w / 1000.0, h / 1000.0, 0.1});
  citra_view v{};
  v.center_x = 0.5 * (b.min_x + b.max_x);
  v.center_y = 0.5 * (b.min_y + b.max_y);
  v.meters_per_pixel = mpp;
  v.width = uint32_t(std::min(1000.0, std::ceil(w / mpp)));
  v.height = uint32_t(std::min(1000.0, std::ceil(h / mpp)));
  sim.scene().write_png(v, path);
}

std::string frame_name(const std::string& png, long step) {
  const size_t dot = png.rfind(".png");
  char buf[32];
  std::snprintf(buf, sizeof buf, "_%05ld", step);
  return dot == std::string::npos ? png + buf : png.substr(0, dot) + buf + ".png";
}

void report(const Args& o, const citra::sumo::CoSim& sim, const std::vector<double>& t_total) {
  const citra::sumo::Stats& s = sim.stats();
  const double dt = sim.step_length();
  const double n = s.steps > 0 ? double(s.steps) : 1.0;
  std::printf("co-simulation report (model '%s', share %.2f, seed %llu, target speed %s, latent scale %g)\n",
              sim.model_variant().c_str(), o.share, (unsigned long long)o.seed, o.target_speed.c_str(), o.latent_scale);
  std::printf("  backend               %s; SUMO step %.3g s, %d model step(s) per SUMO step\n", citra::sumo::backend(),
              dt, sim.substeps());
  std::printf("  steps                 %ld (%.1f s simulated), %.0f vehicle-steps, at most %ld vehicles at once\n",
              s.steps, s.steps * dt, s.agent_steps, s.max_agents);
  std::printf("  vehicles              control-itra %ld, SUMO %ld\n", s.citra_vehicles, s.sumo_vehicles);
  std::printf("  collisions            control-itra %ld (with citra %ld, with SUMO %ld); SUMO-driven %ld (with citra %ld)\n",
              s.citra_collisions, s.citra_collisions_with_citra, s.citra_collisions_with_sumo, s.sumo_collisions,
              s.sumo_collisions_with_citra);
  std::printf("                        (events: a car's box starts to overlap another's, as citra checks them)\n");
  std::printf("  off-road events       control-itra %ld, SUMO-driven %ld\n", s.citra_off_road, s.sumo_off_road);
  std::printf("  red lights run        control-itra %ld, SUMO-driven %ld\n", s.citra_red_lights, s.sumo_red_lights);
  std::printf("  reached route end     control-itra %ld, SUMO %ld (arrived)\n", s.citra_reached_end, s.sumo_arrived);
  std::printf("  citra cars abandoned  %ld (handed back to SUMO: %ld off road 5 s, %ld SUMO could not place); removed by SUMO %ld\n",
              s.handed_back_off_road + s.handed_back_unplaceable, s.handed_back_off_road, s.handed_back_unplaceable,
              s.removed_by_sumo);
  std::printf("  hand-backs            %ld in all (route end %ld, stops %ld, requested %ld); retaken after a stop %ld; rerouted %ld; missed turns re-routed %ld\n",
              s.handed_back, s.handed_back - s.handed_back_off_road - s.handed_back_unplaceable - s.handed_back_stop -
                                 s.handed_back_requested,
              s.handed_back_stop, s.handed_back_requested, s.retaken, s.rerouted, s.missed_turns);
  std::printf("  waypoints skipped     %ld (passed within 6 m without being reached)\n", s.waypoints_skipped);
  std::printf("  stops dropped         %ld (came to too fast to brake for)\n", s.stops_dropped);
  std::printf("  SUMO teleports        %ld; SUMO-detected collisions %ld (pairs that begin to collide)\n", s.sumo_teleports,
              s.sumo_collisions_reported);
  std::printf("  wall time per step    mean %.2f ms, p50 %.2f, p95 %.2f, max %.2f\n", 1e3 * mean(t_total),
              1e3 * percentile(t_total, 0.5), 1e3 * percentile(t_total, 0.95), 1e3 * percentile(t_total, 1.0));
  std::printf("    of which (means)    SUMO step %.2f ms, citra step %.2f ms, mirroring in %.2f ms, write-back %.2f ms\n",
              1e3 * s.t_sumo / n, 1e3 * s.t_model / n, 1e3 * s.t_mirror / n, 1e3 * s.t_write_back / n);
  double total = 0;
  for (double t : t_total) total += t;
  std::printf("  real-time factor      %.1fx (%.1f s simulated in %.2f s)\n", total > 0 ? s.steps * dt / total : 0,
              s.steps * dt, total);
}

}  // namespace

int main(int argc, char** argv) {
  const Args o = parse(argc, argv);
  const auto t0 = Clock::now();
  bool started = false;
  try {
    start_sumo(o);
    started = true;
    citra::sumo::Options opt;
    opt.model = o.model;
    opt.seed = o.seed;
    opt.net_file = o.net;  // empty: SUMO's own net-file
    opt.waypoint_spacing = o.spacing;
    opt.select.share = o.share;
    opt.select.max_controlled = o.max_citra;
    if (!o.vclasses.empty()) opt.select.vclasses = o.vclasses;
    opt.select.vtypes = o.vtypes;
    opt.select.id_regex = o.id_regex;
    opt.minor_green = o.minor_green == "yellow" ? citra::sumo::MinorGreen::yellow
                      : o.minor_green == "red"  ? citra::sumo::MinorGreen::red
                                                : citra::sumo::MinorGreen::green;
    opt.target_speed = o.target_speed == "lane-limit" ? citra::sumo::TargetSpeed::lane_limit : citra::sumo::TargetSpeed::none;
    opt.latent_scale = o.latent_scale;
    citra::sumo::CoSim sim(opt);
    std::vector<double> t_total;
    for (long step = 0; step < o.steps; step++) {
      const auto ts = Clock::now();
      sim.step();
      t_total.push_back(seconds_since(ts));
      if (o.png_every > 0 && !o.png.empty() && step % o.png_every == 0) write_png(sim, frame_name(o.png, step));
      if (step == o.screenshot_step) citra::sumo::screenshot(o.screenshot_file);
      if (o.verbose && step % 100 == 0)
        std::printf("t %6.1f s: %zu driven by control-itra\n", citra::sumo::time(), sim.driven().size());
      if (citra::sumo::min_expected_vehicles() == 0) break;
    }
    if (!o.png.empty()) write_png(sim, o.png);
    citra::sumo::close();
    started = false;
    report(o, sim, t_total);
    std::printf("  total wall time       %.2f s (load included)\n", seconds_since(t0));
    return 0;
  } catch (const citra::Error& e) {
    std::fprintf(stderr, "sumo_cosim: citra error: %s\n", e.what());
    if (started) citra::sumo::close();
    return 2;
  } catch (const std::exception& e) {
    // SUMO's TraCIException is a std::runtime_error; so are the component's own refusals.
    std::fprintf(stderr, "sumo_cosim: SUMO error: %s\n", e.what());
    return 3;
  }
}
