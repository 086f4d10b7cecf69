"""A 20 s rollout plotted with matplotlib, notebook style: run it whole, or
cell by cell (`# %%`) in an editor that understands cells; no Jupyter needed.

Two model-driven cars cross a SUMO junction under the map's own signal plan
(one steered by waypoints, one by a target speed) past a parked host car.
Left: their paths over the library's top-down picture; right: speed over time.

    python python/examples/plot_rollout.py [out.png]
"""
# %% Set-up
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")           # files only; drop this line for windows on screen
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import citra  # noqa: E402

OUT = sys.argv[1] if len(sys.argv) > 1 else "rollout.png"
STEPS = 200
dt = citra.contract()["dt"]

# %% The scene
junction = citra.Map.load(Path(__file__).resolve().parents[2] / "tests/fixtures/maps/tiny.net.xml")
scene = citra.Scene(junction, citra.Model.default(), seed=7)
waypoints = [(50.0, 58.4), (61.6, 70.0), (61.6, 100.0)]
turner = scene.add_agent((20.0, 58.4, 0.0, 8.0))
scene.set_waypoints(turner, waypoints)
slow = scene.add_agent((100.0, 61.6, math.pi, 10.0))
scene.set_target_speed(slow, 4.0)
parked = scene.add_agent((58.4, 95.0, -math.pi / 2, 0.0), mode=citra.ControlMode.HOST)
scene.run_light_programs()
labels = {turner: "waypoints (left turn)", slow: "target speed 4 m/s", parked: "parked (host)"}

# %% Roll out, recording every agent's state after each step
ids, first = scene.agent_states()
states = np.empty((STEPS + 1,) + first.shape)
states[0] = first
for t in range(1, STEPS + 1):
    scene.step()
    states[t] = scene.agent_states()[1]
reports = {r.id: r for r in scene.agents()}
for i in ids:
    r = reports[int(i)]
    print(f"{labels[int(i)]:22s} waypoints {r.waypoints_reached}/{r.waypoints_total}  "
          f"collision steps {r.collision_steps}  off-road steps {r.off_road_steps}  red lights {r.red_light_violations}")

# %% Paths over the top-down picture, speeds over time
center, mpp, size = (60.0, 60.0), 0.2, 600
half = size * mpp / 2
picture = scene.render_topdown(center, meters_per_pixel=mpp, width=size, height=size)
fig, (ax_map, ax_speed) = plt.subplots(1, 2, figsize=(12, 5.5))
# row 0 of the picture is its northern edge: imshow's default origin puts it on top
ax_map.imshow(picture, extent=(center[0] - half, center[0] + half, center[1] - half, center[1] + half))
time = np.arange(STEPS + 1) * dt
for k, i in enumerate(ids):
    line, = ax_map.plot(states[:, k, 0], states[:, k, 1], lw=2, label=labels[int(i)])
    ax_speed.plot(time, states[:, k, 3], color=line.get_color(), label=labels[int(i)])
ax_map.scatter(*np.array(waypoints).T, marker="x", color="white", zorder=3, label="waypoints")
ax_map.set(xlabel="x (m)", ylabel="y (m)", title=f"{STEPS * dt:.0f} s on {Path(junction.path).name}")
ax_map.legend(loc="lower left", fontsize=8)
ax_speed.axhline(4.0, color="gray", ls="--", lw=1, label="target speed")
ax_speed.set(xlabel="time (s)", ylabel="speed (m/s)", title="speed")
ax_speed.legend(fontsize=8)
fig.tight_layout()
fig.savefig(OUT, dpi=100)
scene.close()
print("wrote", OUT)
