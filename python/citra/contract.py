"""The runtime's model contract, read from the library (citra_contract_json).

One source for every number the runtime applies and a training pipeline
must match: dt, the waypoint radius, the target-speed tolerance, the
condition rules, the standard raster and its channels, the model's input and
output names and shapes, the metadata format and key.
"""
from __future__ import annotations

import functools
import json
from typing import Any

from . import _library


@functools.cache
def _contract_text() -> str:
    lib = _library.library()
    return _library.read_string(lib.citra_contract_json, context="reading the model contract")


def contract() -> dict[str, Any]:
    """The contract as a dict (a fresh copy each call; the library is asked once).

    Keys: format, version, metadata_key, dt, waypoint_radius,
    target_speed_tolerance (the defaults: a model's metadata may set its own
    within model_step_rule_bounds, see Scene.step_rules), condition_rules, standard_raster (width, height,
    meters_per_pixel, ego_col, ego_row, channels), channels (every plane the
    renderer draws, the standard raster's first), max_coordinate,
    inputs and outputs (each a list of {name, shape, dtype}).
    """
    return json.loads(_contract_text())
