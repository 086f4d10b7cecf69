"""citra.contract() says what the runtime actually applies: each value is
checked against the library's behaviour, not against a copy of it."""
import dataclasses
import math

import numpy as np
import onnx
import pytest
from conftest import FIXTURE_MODEL

import citra

HOST = citra.ControlMode.HOST


@pytest.fixture(scope="module")
def c(lib_available):
    return citra.contract()


def test_contract_is_a_fresh_copy_each_call(lib_available):
    mine = citra.contract()
    mine["dt"] = -1.0
    mine["standard_raster"]["channels"].clear()
    again = citra.contract()
    assert again["dt"] > 0 and len(again["standard_raster"]["channels"]) > 0


def test_dt_is_the_step_the_runtime_integrates(c, junction, fixture_model):
    # kinematic bicycle: the box centre moves v' dt along its velocity, v' the new speed
    with citra.Scene(junction, fixture_model, seed=1) as sc:
        a = sc.add_agent((20.0, 58.4, 0.0, 5.0))
        before = sc.agent(a).state
        sc.step()
        after = sc.agent(a).state
    assert after.speed != before.speed
    assert math.hypot(after.x - before.x, after.y - before.y) == pytest.approx(after.speed * c["dt"], rel=1e-9)


def _waypoint_reached(junction, distance) -> bool:
    with citra.Scene(junction) as sc:          # render-only: conditions advance for host agents too
        a = sc.add_agent((20.0, 58.4, 0.0, 0.0), mode=HOST)
        sc.set_waypoints(a, [(20.0 + distance, 58.4), (90.0, 58.4)])
        sc.step()
        return sc.agent(a).waypoints_reached == 1


def test_waypoint_radius_is_where_waypoints_count_as_reached(c, junction):
    r = c["waypoint_radius"]
    assert _waypoint_reached(junction, r - 1e-6) and not _waypoint_reached(junction, r + 1e-6)


def _target_speed_reached(junction, speed, target) -> bool:
    with citra.Scene(junction) as sc:
        a = sc.add_agent((20.0, 58.4, 0.0, speed), mode=HOST)
        sc.set_target_speed(a, target)
        sc.step()
        return sc.agent(a).target_speed_reached


def test_target_speed_tolerance_is_the_reach_rule(c, junction):
    tol = c["target_speed_tolerance"]
    assert _target_speed_reached(junction, 5.0, 5.0 + tol - 1e-6)
    assert not _target_speed_reached(junction, 5.0, 5.0 + tol + 1e-6)


def test_standard_raster_is_what_render_only_scenes_and_the_default_model_use(c, junction):
    r = citra.Raster.standard()
    assert c["standard_raster"] == {"width": r.width, "height": r.height, "meters_per_pixel": r.meters_per_pixel,
                                    "ego_col": r.ego_col, "ego_row": r.ego_row, "channels": list(r.channels)}
    # "channels" lists every plane the renderer draws, the standard ones first
    assert c["channels"][:len(r.channels)] == list(r.channels) and c["channels"][len(r.channels):] == ["lane_centres", "oncoming_lanes", "oncoming_lanes_net",
                                                                                                  "yield_lines"]
    # the shipped model sees the standard raster and, beyond it, the lanes running against the ego
    assert citra.Model.default().info.raster == dataclasses.replace(r, channels=r.channels + ("oncoming_lanes",))
    with citra.Scene(junction) as sc:
        assert sc.raster == r and sc.birdview_shape == (len(r.channels), r.height, r.width)
        a = sc.add_agent((20.0, 58.4, 0.0, 0.0), mode=HOST)
        ego = sc.render_birdview(a)[r.channels.index("ego")]
    # planes hold each pixel's coverage: their sum is the box area in pixels,
    # their centroid the box centre at (ego_col, ego_row); pixel k spans [k, k + 1)
    body = citra.AgentBody.default()
    assert ego.sum() == pytest.approx(body.length * body.width / r.meters_per_pixel ** 2, rel=0.05)
    rows, cols = np.indices(ego.shape) + 0.5
    assert (rows * ego).sum() / ego.sum() == pytest.approx(r.ego_row, abs=0.1)
    assert (cols * ego).sum() / ego.sum() == pytest.approx(r.ego_col, abs=0.1)


def test_inputs_and_outputs_are_the_models_graph_names(c):
    graph = onnx.load(str(FIXTURE_MODEL)).graph
    assert [i.name for i in graph.input] == [i["name"] for i in c["inputs"]]
    assert [o.name for o in graph.output] == [o["name"] for o in c["outputs"]]
    assert {i["dtype"] for i in c["inputs"] + c["outputs"]} == {"float32"}
    meta = {p.key for p in onnx.load(str(FIXTURE_MODEL)).metadata_props}
    assert c["metadata_key"] in meta


def test_max_coordinate_is_the_accepted_range(c, junction):
    with citra.Scene(junction) as sc:
        sc.add_agent((c["max_coordinate"] * 0.999, 0.0, 0.0, 0.0), mode=HOST)
        with pytest.raises(citra.CitraError) as e:
            sc.add_agent((c["max_coordinate"] * 1.001, 0.0, 0.0, 0.0), mode=HOST)
    assert e.value.status == citra.Status.INVALID_ARGUMENT
