"""CARLA / torchdrivesim (left-handed, y south) <-> our CARLA nets
(`onnx/datasets/v2/maps/carla_Town*.net.xml`, the OpenDRIVE frame, y north):
x -> x, y -> -y, heading -> -heading. The map is the same set of roads; only
the y axis is mirrored (DATA.md, "CARLA frame")."""
from __future__ import annotations

import math

import numpy as np


def wrap(a):
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


def carla_to_net_xy(xy):
    p = np.asarray(xy, dtype=np.float64).copy()
    p[..., 1] = -p[..., 1]
    return p


def carla_to_net_state(s):
    """(x, y, heading, speed) in CARLA -> the net frame."""
    s = np.asarray(s, dtype=np.float64).copy()
    s[..., 1] = -s[..., 1]
    s[..., 2] = wrap(-s[..., 2])
    return s


net_to_carla_state = carla_to_net_state   # the mirror is its own inverse
net_to_carla_xy = carla_to_net_xy
