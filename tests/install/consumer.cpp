// consumer.cpp: an out-of-tree C++ program using the header-only wrapper
// citra.hpp against an installed control-itra (make test-install).
//
//   usage: consumer_cpp PREFIX   (checks that ONNX Runtime came from PREFIX/lib)
#include <citra.hpp>

#include <cmath>
#include <cstdio>
#include <string>

int main(int argc, char** argv) {
  const std::string prefix = argc > 1 ? argv[1] : "";
  try {
    citra::Model model = citra::Model::load_default();
    std::string ort(4096, '\0');
    size_t n = 0;
    citra::check(citra_runtime_path(&ort[0], ort.size(), &n), "citra_runtime_path");
    ort.resize(n);
    if (!prefix.empty() && ort.compare(0, prefix.size(), prefix) != 0) {
      std::fprintf(stderr, "ONNX Runtime loaded from %s, not from the installed %s\n", ort.c_str(), prefix.c_str());
      return 1;
    }
    citra_point road[4] = {{0, -4}, {100, -4}, {100, 4}, {0, 4}};
    citra_polygon poly = {road, 4};
    citra_map_geometry g = citra::sized<citra_map_geometry>();
    g.polygons = &poly;
    g.polygon_count = 1;
    citra::Map map = citra::Map::from_geometry(g);
    citra::Scene scene(model, map, /*seed=*/1);
    const uint64_t car = scene.add_agent({10, -2, 0, 5});
    scene.set_waypoints(car, {{40, -2}, {70, -2}});
    scene.set_target_speed(car, 8.0);
    // A host-driven car the model sees: the SUMO frame helpers give its centre.
    const uint64_t host =
        scene.add_agent(citra::sumo::state_from_sumo(92.25, 2, 270, 0, 4.5), CITRA_CONTROL_MODE_HOST);
    for (int t = 0; t < 20; t++) scene.step();
    const citra_agent_report r = scene.agent(car);
    if (!(r.state.x > 15) || scene.agents().size() != 2 || std::fabs(scene.agent(host).state.x - 94.5) > 1e-9) {
      std::fprintf(stderr, "unexpected scene: car x %.2f, host x %.2f\n", r.state.x, scene.agent(host).state.x);
      return 1;
    }
    // Errors become citra::Error with the status and message.
    try {
      scene.set_target_speed(12345, 3.0);
      std::fprintf(stderr, "expected citra::Error for an unknown agent\n");
      return 1;
    } catch (const citra::Error& e) {
      if (e.status() != CITRA_STATUS_NOT_FOUND) {
        std::fprintf(stderr, "wrong status %d: %s\n", e.status(), e.what());
        return 1;
      }
    }
    citra::Scene moved = std::move(scene);  // handles move, and free once
    std::printf("consumer_cpp: control-itra %s (model '%s'), car at x %.1f after %llu steps: OK\n",
                citra::version().c_str(), model.variant().c_str(), r.state.x,
                (unsigned long long)moved.steps());
    return 0;
  } catch (const citra::Error& e) {
    std::fprintf(stderr, "citra error: %s\n", e.what());
    return 1;
  }
}
