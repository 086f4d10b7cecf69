"""The birdview must look the same whatever format a map comes from (issue
10): a CARLA town from torchdrivesim's Lanelet2 file and from our own
netconvert'ed OpenDRIVE (citra_data.maps.build_opendrive, as the dataset
builds it) rendered at the same poses on the Lanelet2 lanes, IoU of each
static channel (drivable area, lane boundaries) per pose, median held.

Measured on 2026-12-16 (200 poses; onnx/DATA.md "v2"):

| town | drivable area | lane boundaries |
|---|---:|---:|
| Town01 | 0.980 | 0.813 |
| Town03 | 0.899 | 0.911 |

(before leaving out OpenDRIVE's parking and bidirectional lanes, Town03 was
0.76 / 0.74). What remains, and why it is left:
- Town03 drivable area: netconvert's junction polygons fill the gore
  between roads that split or merge; Lanelet2 has only the lanelets there.
  The junction polygon is what SUMO itself calls the junction's area.
- Town01 lane boundaries: the line between opposite directions is dashed
  in the Lanelet2 file; a SUMO net does not say how that line is marked, so
  the loader draws the left edge of each direction solid.
The thresholds sit just under those figures: a change that makes either
source look less like the other fails here.
"""
import re
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import citra  # noqa: E402

from citra_eval import towns  # noqa: E402

THRESHOLDS = {"Town01": (0.96, 0.78), "Town03": (0.88, 0.89)}   # median IoU: drivable area, lane boundaries
POSES = 120


def _poses(lanes, n, rng):
    out = []
    while len(out) < n:
        ln = lanes.lanes[rng.integers(len(lanes.lanes))]
        if ln.length < 2:
            continue
        s = rng.uniform(0, ln.length)
        p = towns.point_at(ln.centre, s)
        out.append((p[0], p[1], towns.heading_of(ln.centre, s)))
    return np.array(out)


def _static_views(m, poses):
    scene = citra.Scene(m)
    agent = scene.add_agent([*poses[0, :2], poses[0, 2], 0.0])
    views = []
    for x, y, h in poses:
        scene.set_agent_state(agent, [x, y, h, 0.0])
        views.append(scene.render_birdview(agent)[:2] > 0.5)
    return np.stack(views)        # [n, 2 (drivable, boundaries), H, W]


def _net_offset(path):
    head = Path(path).read_text()[:20000]
    m = re.search(r'netOffset="([^"]+)"', head)
    return np.array([float(v) for v in m.group(1).split(",")]) if m else np.zeros(2)


@pytest.mark.parametrize("town", sorted(THRESHOLDS))
def test_lanelet2_and_opendrive_rasters_agree(town, tmp_path):
    from citra_data import maps
    from citra_data.locations import carla_xodr
    net = tmp_path / f"{town}.net.xml"
    maps.build_opendrive(carla_xodr(town, tmp_path), net, tmp_path)
    tf = towns.town_files(town)
    l2 = citra.Map.load(tf.osm, left_handed=True)
    sumo = citra.Map.load(net)
    off = _net_offset(net)     # both are in CARLA's frame, y mirrored; netconvert adds no offset here
    assert np.allclose(off, 0.0), off
    poses = _poses(towns.Lanes(tf.osm), POSES, np.random.default_rng(0))
    a, b = _static_views(l2, poses), _static_views(sumo, poses)
    inter = (a & b).sum((2, 3))
    union = np.maximum((a | b).sum((2, 3)), 1)
    median = np.median(inter / union, axis=0)
    want = THRESHOLDS[town]
    assert median[0] >= want[0] and median[1] >= want[1], (
        f"{town}: median IoU drivable {median[0]:.3f} (>= {want[0]}), lane boundaries {median[1]:.3f} (>= {want[1]})")
