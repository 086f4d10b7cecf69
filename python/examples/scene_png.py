"""Three cars on a SUMO junction, driven by the embedded model for 8 s, as a PNG.

    python python/examples/scene_png.py [out.png]
"""
import math
import sys
from pathlib import Path

import citra

out = sys.argv[1] if len(sys.argv) > 1 else "scene.png"
junction = citra.Map.load(Path(__file__).resolve().parents[2] / "tests/fixtures/maps/tiny.net.xml")
with citra.Scene(junction, citra.Model.default(), seed=42) as scene:   # junction centre (60, 60)
    left = scene.add_agent((20.0, 58.4, 0.0, 8.0))                      # eastbound, turns left (north)
    scene.set_waypoints(left, [(50.0, 58.4), (61.6, 70.0), (61.6, 100.0)])
    slow = scene.add_agent((100.0, 61.6, math.pi, 10.0))                # westbound, told to slow down
    scene.set_target_speed(slow, 4.0)
    scene.add_agent((58.4, 95.0, -math.pi / 2, 0.0), mode=citra.ControlMode.HOST)   # parked, seen by the others
    scene.run_light_programs()                                          # the map's own signal plan
    for _ in range(80):
        scene.step()
    for r in scene.agents():
        print(f"agent {r.id}: ({r.state.x:6.1f}, {r.state.y:6.1f}) {r.state.speed:4.1f} m/s, "
              f"waypoints {r.waypoints_reached}/{r.waypoints_total}, off-road steps {r.off_road_steps}")
    scene.write_png(out, center=(60.0, 60.0), meters_per_pixel=0.2, width=600, height=600)
print("wrote", out)
