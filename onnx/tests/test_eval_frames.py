"""CARLA (left-handed) <-> our CARLA nets (OpenDRIVE frame)."""
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from citra_eval import frames as F  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
from citra_data.loader import DEFAULT_ROOT  # noqa: E402
MAPS = DEFAULT_ROOT / "maps"


def test_mirror():
    s = F.carla_to_net_state([10.0, 20.0, 0.5, 3.0])
    assert s.tolist() == pytest.approx([10.0, -20.0, -0.5, 3.0])
    assert F.net_to_carla_state(s).tolist() == pytest.approx([10.0, 20.0, 0.5, 3.0])
    assert F.carla_to_net_xy([[1.0, 2.0], [3.0, -4.0]]).tolist() == [[1.0, -2.0], [3.0, 4.0]]


def test_heading_mirror_keeps_motion_consistent():
    # moving along heading h in CARLA and mirroring equals mirroring then moving along -h
    h, v = 2.3, 1.0
    c0 = np.array([5.0, 7.0])
    c1 = c0 + v * np.array([math.cos(h), math.sin(h)])
    n0, n1 = F.carla_to_net_xy(c0), F.carla_to_net_xy(c1)
    hn = F.carla_to_net_state([*c0, h, v])[2]
    assert (n1 - n0).tolist() == pytest.approx([math.cos(hn), math.sin(hn)])


def test_wrap():
    assert float(F.wrap(3 * math.pi)) == pytest.approx(-math.pi) or float(F.wrap(3 * math.pi)) == pytest.approx(math.pi)
    assert float(F.wrap(-0.1)) == pytest.approx(-0.1)


@pytest.mark.skipif(not (MAPS / "carla_Town01.net.xml").exists(), reason="dataset maps not built")
def test_torchdriveenv_town01_route_lies_on_our_net():
    # waypoints of TorchDriveEnv's Town01 validation case (CARLA frame, copied
    # from the first and last points of validation_cases.yml case 4)
    from citra_eval.ood import LaneIndex
    lanes = LaneIndex(MAPS / "carla_Town01.net.xml")
    carla = np.array([[196.55258836675765, 55.15273370007263], [87.33938029368927, 84.76987487243018]])
    mirrored = [lanes.distance(p).min() for p in F.carla_to_net_xy(carla)]
    unmirrored = [lanes.distance(p).min() for p in carla]
    assert max(mirrored) < 2.0
    assert min(unmirrored) > 10.0
