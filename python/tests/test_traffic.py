"""citra.traffic: rule-based drivers on the library's lanes (citra.gym's
traffic="rules"), and the map's lane binding they drive on. The towns are
torchdrivesim's Lanelet2 CARLA maps (citra.torchdrive fetches the wheel)."""
import math

import numpy as np
import pytest

import citra
import citra.gym as cg
import citra.torchdrive as tdv
from citra.traffic import LaneFollowers, LaneGraph
from citra.types import ControlMode, LightState
from conftest import FIXTURE_MODEL


@pytest.fixture(scope="module")
def town01(lib_available):
    return tdv.load_town("Town01")


@pytest.fixture(scope="module")
def model(lib_available):
    return citra.Model.load(FIXTURE_MODEL)


def test_lanes_through_the_binding(town01, lib_available):
    m = town01
    assert m.lane_count > 100
    lane = m.lane(0)
    assert lane.points.shape[1] == 2 and len(lane.points) >= 2 and lane.length > 0 and lane.width > 0
    seg = np.linalg.norm(np.diff(lane.points, axis=0), axis=1).sum()
    assert lane.length == pytest.approx(seg, rel=1e-6)
    for k in lane.successors:           # a successor starts where this lane ends
        assert np.linalg.norm(m.lane(k).points[0] - lane.points[-1]) < 0.5
        assert 0 in m.lane(k).predecessors
    x, y, h = m.lane_pose_at(0, 0.5 * lane.length)
    pos = m.nearest_lane(x, y, h, 0.1)
    assert pos.lane == 0 and abs(pos.lateral_offset) < 1e-6 and pos.s == pytest.approx(0.5 * lane.length, abs=1e-6)
    assert m.point_on_road(x, y)
    back = m.nearest_lane(x, y, h + math.pi, 0.1)
    assert back is None or back.lane != 0
    lines = m.light_stop_lines(0)
    assert lines and all(math.hypot(*ln.direction) == pytest.approx(1.0) for ln in lines)
    assert lines[0].light_id == m.light_ids[0]
    bare = citra.Map.from_geometry([[(0, 0), (10, 0), (10, 10)]])
    assert bare.lane_count == 0 and bare.nearest_lane(5.0, 1.0, 0.0) is None


def _straight_lane(m, min_length=150.0):
    """The longest lane of the map that runs straight (heading within 0.02 rad)."""
    best = None
    for i in range(m.lane_count):
        lane = m.lane(i)
        d = np.diff(lane.points, axis=0)
        if lane.length > min_length and np.ptp(np.unwrap(np.arctan2(d[:, 1], d[:, 0]))) < 0.02:
            if best is None or lane.length > m.lane(best).length:
                best = i
    return best


def test_a_driver_stops_behind_a_standing_car_and_follows_it_off(town01, model):
    m = town01
    lane = _straight_lane(m)
    sc = citra.Scene(m, model, seed=0)
    body = (4.6, 2.0, 1.8)
    lead_pose = m.lane_pose_at(lane, 90.0)
    lead = sc.add_agent(lead_pose + (0.0,), body=body, mode=ControlMode.HOST_ACTION)
    start = m.lane_pose_at(lane, 20.0) + (10.0,)
    me = sc.add_agent(start, body=body, mode=ControlMode.HOST_ACTION)
    drv = LaneFollowers(m, [me], [start], [body], model.info, seed=0)
    sc.set_action(lead, -1.0, 0.0)                        # the leader stands
    for _ in range(150):
        ids, states = sc.agent_states()
        sc.set_actions(drv.ids, drv.actions(ids, states))
        sc.step()
        assert not sc.agent(me).collision and not sc.agent(me).off_road
    r, q = sc.agent(me).state, sc.agent(lead).state
    gap = math.hypot(q.x - r.x, q.y - r.y) - body[0]
    assert r.speed < 0.3 and 1.0 < gap < 6.0, (r, gap)
    sc.set_action(lead, 1.0, 0.0)                         # the leader drives off: so does the driver
    for _ in range(60):
        ids, states = sc.agent_states()
        sc.set_actions(drv.ids, drv.actions(ids, states))
        sc.step()
    assert sc.agent(me).state.speed > 2.0 and not sc.agent(me).collision


def _lane_with_a_stop_line(m, graph, before=45.0):
    for i, stops in enumerate(graph.stops):
        if stops and stops[0][0] > before:
            return i, stops[0]
    raise AssertionError("no lane with a stop line far enough from its start")


def test_a_driver_stops_at_red_and_goes_at_green(town01, model):
    m = town01
    graph = LaneGraph(m)
    lane, (s_stop, light) = _lane_with_a_stop_line(m, graph)
    sc = citra.Scene(m, model, seed=0)
    body = (4.6, 2.0, 1.8)
    start = m.lane_pose_at(lane, s_stop - 40.0) + (8.0,)
    me = sc.add_agent(start, body=body, mode=ControlMode.HOST_ACTION)
    drv = LaneFollowers(m, [me], [start], [body], model.info, seed=0, graph=graph)
    red = np.full(len(m.light_ids), int(LightState.RED), dtype=np.uint32)
    green = np.full(len(m.light_ids), int(LightState.GREEN), dtype=np.uint32)
    for lights, steps in ((red, 120), (green, 80)):
        sc.set_light_states(lights)
        for _ in range(steps):
            ids, states = sc.agent_states()
            sc.set_actions(drv.ids, drv.actions(ids, states, lights))
            sc.step()
            rep = sc.agent(me)
            assert not rep.red_light and not rep.off_road and not rep.collision
        if lights is red:
            front = m.nearest_lane(rep.state.x, rep.state.y, rep.state.heading, 0.5).s + 0.5 * body[0]
            assert rep.state.speed < 0.3 and s_stop - 5.0 < front < s_stop, (rep.state, front, s_stop)
    assert sc.agent(me).state.speed > 3.0
    assert sc.agent(me).red_light_violations == 0


def test_rule_traffic_in_the_gym_keeps_to_the_road_and_the_lights(lib_available):
    """The waypoint suite's own starts (TorchDriveEnv's ~90 cars a scene)
    with traffic="rules", the ego braking to a stop: over 15 s the rule
    drivers leave the road or collide rarely (cars placed on a red stop line
    or next to another at the start aside: the first 2 s are not counted),
    run no red light and keep moving. The same starts with the model's
    traffic: ~38% off road, ~38% collided (the figures in docs/gym.md)."""
    env = cg.WaypointSuiteEnv("training", model=str(FIXTURE_MODEL), traffic="rules")
    cars = bad = red = 0
    speeds = []
    for seed in (0, 3):
        _, info = env.reset(seed=seed)
        traffic = {o["id"] for o in env.others if o.get("traffic")}
        assert traffic and set(int(i) for i in env._drivers.ids) == traffic
        hurt = set()
        for t in range(150):
            env.step([-2.0, 0.0])
            if t < 20:
                continue
            for r in env._scene.agents():
                if r.id in traffic:
                    if r.off_road or (r.collision and r.collided_with != env.ego):
                        hurt.add(r.id)
                    red += bool(r.red_light)
        speeds += [env._scene.agent(i).state.speed for i in traffic]
        cars += len(traffic)
        bad += len(hurt)
    assert cars > 150
    assert bad <= 0.02 * cars and red == 0, (bad, red, cars)
    assert np.mean(speeds) > 2.0
    env.close()


def test_rule_traffic_repeats_with_a_seed_and_hands_cars_to_pettingzoo(lib_available):
    env = cg.WaypointSuiteEnv("validation", model=str(FIXTURE_MODEL), traffic="rules")
    runs = []
    for _ in range(2):
        env.reset(seed=11)
        for _ in range(30):
            env.step([0.5, 0.0])
        runs.append(env._scene.agent_states()[1].copy())
    assert np.array_equal(runs[0], runs[1])
    env.close()
    from citra.pettingzoo import WaypointSuiteParallelEnv         # the test extra installs pettingzoo
    pz = WaypointSuiteParallelEnv("validation", egos=3, model=str(FIXTURE_MODEL), traffic="rules")
    obs, infos = pz.reset(seed=0)
    driven = {int(i) for i in pz.env._drivers.ids}
    assert len(pz.agents) == 3 and not any(infos[a]["id"] in driven for a in pz.agents)
    for _ in range(5):
        pz.step({a: np.zeros(2) for a in pz.agents})
    pz.close()
