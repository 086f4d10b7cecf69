"""Frame, class and traffic-light conventions shared with the Rust runtime.

Frame: metres, x east, y north, heading in radians counter-clockwise from +x,
positions are the centre of the vehicle's bounding box, in the raw SUMO
network frame (the coordinates of the .net.xml shapes; netOffset is NOT
applied).
"""
from __future__ import annotations

import math

import numpy as np

DT = 0.1  # seconds per frame (10 Hz)

# Where replayed agents absent at a frame are parked (training and
# evaluation scenes): far from every map, inside the library's coordinate
# range (|x| <= 1e7), never in any birdview.
PARK_X, PARK_Y = 5.0e6, 5.0e6

# Agent classes (int8)
CAR, VAN, TRUCK, BUS, MOTORCYCLE = 0, 1, 2, 3, 4
CLASS_NAMES = ("car", "van", "truck", "bus", "motorcycle")

# Traffic-light states (int8)
LIGHT_OFF, LIGHT_RED, LIGHT_YELLOW, LIGHT_GREEN = 0, 1, 2, 3
LIGHT_NAMES = ("off", "red", "yellow", "green")
_SUMO_TL = {"r": LIGHT_RED, "s": LIGHT_RED, "y": LIGHT_YELLOW, "u": LIGHT_YELLOW,
            "G": LIGHT_GREEN, "g": LIGHT_GREEN, "o": LIGHT_OFF, "O": LIGHT_OFF}
_SUMO_TL_LUT = np.zeros(256, dtype=np.int8)
for _c, _v in _SUMO_TL.items():
    _SUMO_TL_LUT[ord(_c)] = _v

# Rear-axle offset (box centre to rear axle) as a fraction of length, used
# when the source gives nothing better (SUMO gives nothing).
LR_FRACTION = {CAR: 0.39, VAN: 0.36, TRUCK: 0.30, BUS: 0.25, MOTORCYCLE: 0.35}

# SUMO vClass -> our class
SUMO_VCLASS = {"passenger": CAR, "private": CAR, "taxi": CAR, "evehicle": CAR,
               "delivery": VAN, "truck": TRUCK, "trailer": TRUCK,
               "bus": BUS, "coach": BUS, "motorcycle": MOTORCYCLE, "moped": MOTORCYCLE}


def light_id(tl_logic_id: str, link_index: int) -> str:
    """A light is one controlled link: "{tlLogicId}:{linkIndex}"."""
    return f"{tl_logic_id}:{int(link_index)}"


def sumo_tl_char(c: str) -> int:
    """SUMO signal character -> int8 light state (unknown chars -> off)."""
    return int(_SUMO_TL.get(c, LIGHT_OFF))


def sumo_tl_states(state: str) -> np.ndarray:
    """SUMO state string (one char per linkIndex) -> int8 array."""
    b = np.frombuffer(state.encode("ascii"), dtype=np.uint8)
    return _SUMO_TL_LUT[b]


def default_lr(length, cls) -> np.ndarray:
    length = np.asarray(length, dtype=np.float64)
    cls = np.asarray(cls)
    frac = np.vectorize(lambda c: LR_FRACTION.get(int(c), 0.39), otypes=[np.float64])(cls) \
        if cls.ndim else LR_FRACTION.get(int(cls), 0.39)
    return (length * frac).astype(np.float32)


def fcd_to_centre(x, y, angle_deg, length):
    """SUMO FCD (front-bumper x, y; angle in degrees clockwise from north)
    -> box centre (cx, cy) and heading in radians CCW from +x, wrapped to
    (-pi, pi]."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    a = np.radians(np.asarray(angle_deg, dtype=np.float64))
    half = 0.5 * np.asarray(length, dtype=np.float64)
    cx = x - half * np.sin(a)
    cy = y - half * np.cos(a)
    heading = wrap_angle(0.5 * math.pi - a)
    return cx, cy, heading


def centre_to_fcd(cx, cy, heading, length):
    """Inverse of fcd_to_centre (front bumper, SUMO angle in degrees)."""
    heading = np.asarray(heading, dtype=np.float64)
    half = 0.5 * np.asarray(length, dtype=np.float64)
    x = np.asarray(cx) + half * np.cos(heading)
    y = np.asarray(cy) + half * np.sin(heading)
    a = np.degrees(0.5 * math.pi - heading) % 360.0
    return x, y, a


def wrap_angle(a):
    """Wrap to (-pi, pi]."""
    a = np.asarray(a, dtype=np.float64)
    w = np.mod(a + math.pi, 2.0 * math.pi) - math.pi
    return np.where(w == -math.pi, math.pi, w)
