"""The gate command's pieces against the library: the lane frame computed in
Python (towns.py) must agree with libcitra's Lanelet2 loader, pure pursuit
must stay on the road, light programs must follow torchdrivesim's timing,
and a --quick gate run must write the full report.

Nothing here skips: without the library, the fixture model, network access
to PyPI (torchdrivesim's and torchdriveenv's wheels) or the dataset
(onnx/datasets/v2, `make_dataset.py`), the tests fail and say why.
"""
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from citra_eval import capi, gate, ood, towns  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
FIXTURE_MODEL = ROOT / "onnx/models/fixture.onnx"


@pytest.fixture(scope="module")
def lib():
    assert capi.library_available(), f"{capi.default_lib_path()} is missing: run `make lib`"
    return capi.Citra()


@pytest.fixture(scope="module", params=towns.TOWNS)
def town(request, lib):
    tf = towns.town_files(request.param)
    m = lib.load_map(tf.osm, left_handed=True)
    return request.param, tf, m, towns.Lanes(tf.osm)


def test_reserved_towns_are_refused():
    for name in ["Town99", "carla_Town98", "town97", "CARLA_TOWN99"]:     # anything not allow-listed
        with pytest.raises(ValueError, match="not allowed"):
            towns.check_town(name)
        with pytest.raises(ValueError, match="not allowed"):
            towns.town_files(name)
    with pytest.raises(ValueError, match="not an allowed"):
        gate._check_location("carla_Town99")
    gate._check_location("carla_Town05")
    assert towns.check_town("carla_Town10HD") == "Town10HD"
    with pytest.raises(ValueError, match="not allowed"):
        towns.check_town("Town05")          # a training town: not one of the gate's towns


def test_projection_matches_library_bounds(town):
    """Every lanelet bound projected and mirrored in Python spans exactly the
    library's map bounds (a wrong projection, origin or mirror moves them)."""
    name, _, m, lanes = town
    pts = np.concatenate([np.concatenate([l.left, l.right]) for l in lanes.lanes])
    assert np.allclose([*pts.min(0), *pts.max(0)], m.bounds, atol=1e-3), (name, m.bounds)
    assert lanes.light_ids == m.light_ids


def test_lane_centres_on_road_by_the_library(town):
    """A car box on our centre line, along our lane direction, is on road by
    the library's own test (all but a handful of points on tight, narrow
    junction lanes); the same points mirrored in y are mostly off road."""
    name, _, m, lanes = town
    sc = capi.Scene(None, m, seed=0)
    ids, wrong = [], []
    for l in lanes.lanes:
        for s in np.arange(0.5, l.length, 3.0):
            p = towns.point_at(l.centre, s)
            h = towns.heading_of(l.centre, s, 0.5)
            ids.append(sc.add_agent((4.6, 1.9, 1.8), (p[0], p[1], h, 0.0), capi.MODE_HOST))
            wrong.append(sc.add_agent((4.6, 1.9, 1.8), (p[0], -p[1], -h, 0.0), capi.MODE_HOST))
    sc.step()
    rep = {r.id: r for r in sc.reports()}
    off = sum(rep[i].off_road for i in ids)
    off_wrong = sum(rep[i].off_road for i in wrong)
    assert len(ids) > 1000
    assert off <= 0.002 * len(ids), f"{name}: {off} of {len(ids)} centre points off road"
    assert off_wrong >= 0.3 * len(wrong), f"{name}: mirrored points should fall off the road ({off_wrong})"


def _crosses_red(m, q, heading, d):
    """Red-light violations of a host car moved straight through q."""
    red = np.full(len(m.light_ids), capi.LIGHT_RED, dtype=np.uint32)
    sc = capi.Scene(None, m, seed=0)
    i = sc.add_agent((4.0, 1.8, 1.5), (*(q - 8.0 * d), heading, 0.0), capi.MODE_HOST)
    for u in np.arange(-8.0, 8.01, 0.5):
        p = q + u * d
        sc.set_lights(red)
        sc.set_states(np.array([i], dtype=np.uint64), np.array([[p[0], p[1], heading, 5.0]]))
        sc.step()
    return sc.report(i).red_light_violations


def _stop_line_checks(m, lanes, with_users):
    out = []
    for sl in lanes.stop_lines:
        if bool(lanes.light_users.get(sl.light_id)) != with_users:
            continue
        _, _, q, h = lanes.nearest(0.5 * (sl.a + sl.b))
        d = np.array([math.cos(h), math.sin(h)])
        out.append((sl.light_id, _crosses_red(m, q, h, d), _crosses_red(m, q, h + math.pi, -d)))
    return out


def test_lane_direction_matches_library_stop_lines(town):
    """Driving along our lane direction through a red stop line is a
    violation by the library's check (which uses the direction the library
    derived from the lanelet listing the light); against it is not."""
    name, _, m, lanes = town
    res = _stop_line_checks(m, lanes, with_users=True)
    assert len(res) >= 10
    bad = [r for r in res if not (r[1] >= 1 and r[2] == 0)]
    assert not bad, f"{name}: (light, along, against) disagree: {bad}"


def test_stop_lines_without_lanelet_users_point_along_the_lane(lib):
    bad = []
    for name in ["Town03", "Town07"]:
        tf = towns.town_files(name)
        m = lib.load_map(tf.osm, left_handed=True)
        res = _stop_line_checks(m, towns.Lanes(tf.osm), with_users=False)
        assert res
        bad += [(name, *r) for r in res if not (r[1] >= 1 and r[2] == 0)]
    assert not bad, bad


def test_successors_continue_the_centre_line(town):
    name, _, _, lanes = town
    gaps = [np.linalg.norm(lanes.lanes[k].centre[0] - l.centre[-1]) for l in lanes.lanes for k in l.successors]
    assert len(gaps) >= len(lanes.lanes)           # every lane goes on somewhere
    assert max(gaps) < 0.5, name
    rng = np.random.default_rng(0)
    r = lanes.route(0, 0.0, 200.0, rng)
    assert r is not None and towns._polyline_length(r) >= 200.0
    assert np.linalg.norm(np.diff(r, axis=0), axis=1).max() < 10.0     # no jumps


TDS_STATE = {"red": 1, "yellow": 2, "green": 3}      # -> capi.LIGHT_*; anything else (none) OFF


class PythonLightPlayback:
    """The Python playback towns.LightProgram used before the library loaded
    torchdrivesim's controllers (kept as the reference the library must
    match): each map light takes the actor whose stop-line box is nearest its
    ref_lines' mean midpoint (CARLA frame), within 3 m; every machine starts
    in a phase drawn from rng with its full duration and ticks by dt."""

    def __init__(self, lanes, stoplines_path, controller_path, map_light_ids):
        tl = [s for s in json.loads(Path(stoplines_path).read_text()) if s["agent_type"] == "traffic_light"]
        pos = np.array([[s["x"], s["y"]] for s in tl])
        mids = {}
        for s in lanes.stop_lines:
            mids.setdefault(s.light_id, []).append(s.mid_source)
        self.actor = []
        for lid in map_light_ids:
            if lid not in mids or not len(pos):
                self.actor.append(None)
                continue
            d = np.linalg.norm(pos - np.mean(mids[lid], axis=0), axis=1)
            j = int(np.argmin(d))
            self.actor.append(str(tl[j]["actor_id"]) if d[j] <= 3.0 else None)
        self.machines = json.loads(Path(controller_path).read_text())

    def states(self, steps, rng, dt=0.1):
        out = np.zeros((steps, len(self.actor)), dtype=np.uint32)
        col = {}
        for j, a in enumerate(self.actor):
            if a is not None:
                col.setdefault(a, []).append(j)
        for fsm in self.machines:
            by_state = {int(p["state"]): p for p in fsm}
            cur = sorted(by_state)[int(rng.integers(len(fsm)))]
            remaining = float(by_state[cur]["duration"])
            for t in range(steps):
                for actor, st in by_state[cur]["actor_states"].items():
                    for j in col.get(str(actor), ()):
                        out[t, j] = TDS_STATE.get(st, 0)
                remaining -= dt
                while remaining <= 1e-9:
                    cur = int(by_state[cur]["next_state"])
                    remaining += float(by_state[cur]["duration"])
        return out


def test_light_program_is_the_python_playback(town):
    """The library's playback of torchdrivesim's controller
    (citra_map_load_light_programs) matches the same lights and shows the
    same states at every step as the Python playback it replaced, for the
    same random initial phases (checked once on 40 seeds x 600 steps per
    town; here 5 x 400)."""
    name, tf, m, lanes = town
    prog = towns.LightProgram(m, tf.stoplines, tf.controller)
    ref = PythonLightPlayback(lanes, tf.stoplines, tf.controller, m.light_ids)
    assert [p is None for p in prog.program_of] == [a is None for a in ref.actor], name
    for seed in range(5):
        assert np.array_equal(prog.states(400, np.random.default_rng(seed)), ref.states(400, np.random.default_rng(seed))), \
            (name, seed)


def test_light_program_follows_torchdrivesim_timing(town):
    """Lights are matched to torchdrivesim's stop lines within 3 m (one
    Town03 light has none and stays off), and each state machine's phases
    last their durations and repeat with the cycle."""
    name, tf, m, lanes = town
    prog = towns.LightProgram(m, tf.stoplines, tf.controller)
    assert len(prog.unmatched) <= (1 if name == "Town03" else 0), (name, prog.unmatched)
    fsm = prog.machines[0]
    cycle = int(round(10 * sum(float(p["duration"]) for p in fsm)))
    st = prog.states(3 * cycle, np.random.default_rng(1))
    cols = [j for j, p in enumerate(prog.program_of) if p == 0]
    assert cols, name
    assert np.array_equal(st[:cycle, cols], st[cycle:2 * cycle, cols])
    assert set(np.unique(st[:, cols])) <= {capi.LIGHT_RED, capi.LIGHT_YELLOW, capi.LIGHT_GREEN}
    # the share of steps each state is shown equals the phase durations of
    # one of the machine's actors (the one the light plays)
    def shares(a):
        out = {}
        for p in fsm:
            k = TDS_STATE[p["actor_states"][a]]
            out[k] = out.get(k, 0) + int(round(10 * float(p["duration"])))
        return out
    for j in cols:
        got = {int(s): int((st[:cycle, j] == s).sum()) for s in np.unique(st[:cycle, j])}
        assert got in [shares(a) for a in fsm[0]["actor_states"]], (name, j, got)


def test_pure_pursuit_stays_on_road_town03(lib):
    """The floor on a short Town03 run: 6 spawns, 12 s each, never off road
    by the library's test, and it gets to its waypoints."""
    _, m, lanes, _ = gate.town_env("Town03")
    rng = np.random.default_rng(5)
    spawns = towns.spawn_cars(lanes, 6, rng, route_len=150.0)
    assert len(spawns) == 6
    reached = []
    for s in spawns:
        sc = capi.Scene(None, m, seed=0)
        i = sc.add_agent(gate.BODY, s.state, capi.MODE_HOST)
        sc.set_waypoints(i, s.waypoints)
        pp = towns.PurePursuit(s.route, gate.BODY, 8.0)
        st = s.state.copy()
        for _ in range(120):
            st = pp.step(st)
            sc.set_states(np.array([i], dtype=np.uint64), st[None].copy())
            sc.step()
        r = sc.report(i)
        assert r.off_road_steps == 0, (s.state, r.state.x, r.state.y)
        reached.append(r.waypoints_reached)
        assert math.dist((r.state.x, r.state.y), s.state[:2]) > 40.0     # it drove
    assert np.mean(reached) >= 3.5


def _straight_run(lights_shown, steps=150, v0=8.0):
    """A light-obeying pure pursuit on a straight 200 m route with one stop
    line at x = 60 (light 0) crossed along +x and one at x = 120 crossed the
    other way (it must not brake for that one). Returns the x positions."""
    route = np.stack([np.linspace(0.0, 200.0, 201), np.zeros(201)], 1)
    lines = [((60.0, -2.0), (60.0, 2.0), (1.0, 0.0), 0), ((120.0, -2.0), (120.0, 2.0), (-1.0, 0.0), 1)]
    pp = towns.LawfulPurePursuit(route, gate.BODY, lines, 8.0)
    assert [k for _, k in pp.crossings] == [0]
    st, xs = np.array([0.0, 0.0, 0.0, v0]), []
    for t in range(steps):
        st = pp.step(st, np.array([lights_shown(t), 1], dtype=np.uint32))
        xs.append(st[0])
    return np.array(xs)


def test_lawful_pure_pursuit_waits_at_red_and_goes_on_green():
    red, green, yellow = int(towns.LightState.RED), int(towns.LightState.GREEN), int(towns.LightState.YELLOW)
    xs = _straight_run(lambda t: red)
    nose = xs + 0.5 * gate.BODY[0]                                    # box centres -> front bumper
    assert 57.0 < nose.max() < 60.0                                   # stopped within ~1-3 m of the line
    xs = _straight_run(lambda t: red if t < 100 else green)
    assert xs[99] + 0.5 * gate.BODY[0] < 60.0 and xs[-1] > 75.0       # waited, then drove on
    xs = _straight_run(lambda t: green)
    assert xs[-1] > 110.0                                              # never braked
    # yellow 13 m before the line: it stops (10.7 m at 3 m/s^2); 7 m before: too late, it goes on
    assert _straight_run(lambda t: green if t < 55 else yellow).max() + 0.5 * gate.BODY[0] < 60.0
    assert _straight_run(lambda t: green if t < 62 else yellow)[-1] > 100.0


def test_waypoints_of_reference_caps_at_the_lawful_floor():
    f = gate.waypoints_of_reference
    assert f({"waypoints_reached": 4}, {"waypoints_reached": 3}) == 1.0     # ran the light: no gain
    assert f({"waypoints_reached": 2}, {"waypoints_reached": 4}) == 0.5
    assert f({"waypoints_reached": 0}, {"waypoints_reached": 0}) == 1.0


def test_spawns_are_model_independent_and_spaced():
    """Common random numbers: the same (town, kind, index) gives the same
    spawns and lights; cars are >= 10 m apart and off the stop lines."""
    a = gate.town_episode_setup("Town01", "multi", 0, 50)
    b = gate.town_episode_setup("Town01", "multi", 0, 50)
    assert len(a[0]) == 50
    assert all(np.array_equal(x.state, y.state) and np.array_equal(x.waypoints, y.waypoints) for x, y in zip(a[0], b[0]))
    assert np.array_equal(a[1], b[1]) and a[2] == b[2]
    xy = np.array([s.state[:2] for s in a[0]])
    d = np.linalg.norm(xy[:, None] - xy[None], axis=-1) + np.eye(len(xy)) * 1e9
    assert d.min() >= 10.0
    _, _, lanes, _ = gate.town_env("Town01")
    assert min(lanes.stop_line_distance(p) for p in xy) >= 8.0
    for s in a[0]:
        assert s.waypoints.shape == (4, 2)
        gaps = np.linalg.norm(np.diff(np.vstack([s.state[:2], s.waypoints]), axis=0), axis=1)
        assert np.all(gaps <= 20.0 + 1e-6) and np.all(gaps > 10.0)     # 20 m along the lane, chords of curves shorter


def test_tde_lanelet2_initialisation(lib):
    """TorchDriveEnv's waypoints, mirrored into the library's frame, lie on
    torchdrivesim's Lanelet2 road; the multi-agent scene is about as dense
    as TorchDriveEnv's (95 agents asked for)."""
    cases = ood.load_cases()
    for case in range(5):
        town = cases["locations"][case]
        tf = towns.town_files(town)
        m = lib.load_map(tf.osm, left_handed=True)
        lanes = towns.Lanes(tf.osm)
        init = ood.make_init_lanelet2(cases, case, 0, True, lanes, seed=0)
        sc = capi.Scene(None, m, seed=0)
        ids = [sc.add_agent((1.0, 1.0, 0.4), (p[0], p[1], 0.0, 0.0), capi.MODE_HOST) for p in init["waypoints"]]
        sc.step()
        assert not any(sc.report(i).off_road for i in ids), (case, town)
        assert 60 <= 1 + len(init["others"]) <= 100, (case, len(init["others"]))
        near = sum(np.linalg.norm(o["state"][:2] - init["ego"]["state"][:2]) < ood.FILL_RADIUS for o in init["others"])
        assert near >= 10
        again = ood.make_init_lanelet2(cases, case, 0, True, lanes, seed=0)
        assert np.array_equal(init["ego"]["state"], again["ego"]["state"])


def test_gate_quick_writes_every_gate(tmp_path):
    """A --quick run with the fixture model: every gate has a value, a
    standard error, a threshold and a verdict; the report, lists and table
    are written. Needs the dataset (make_dataset.py) for the in-distribution part."""
    from citra_data.loader import DEFAULT_ROOT
    assert (Path(DEFAULT_ROOT) / "manifest.json").exists(), \
        f"{DEFAULT_ROOT}/manifest.json missing: build the dataset (onnx/scripts/make_dataset.py --quick)"
    rep = gate.run_gate(FIXTURE_MODEL, tmp_path, quick=True, procs=1)
    on_disk = json.loads((tmp_path / "gate.json").read_text())
    assert on_disk["model"]["variant"] == "fixture" and on_disk["quick"] is True
    ids = [g["id"] for g in on_disk["gates"]]
    assert ids == [g[0] for g in gate.GATES]
    for g in on_disk["gates"]:
        assert g["n"] > 0 and g["status"] in ("PASS", "FAIL"), g
        assert isinstance(g["value"], float) and math.isfinite(g["value"]) and g["se"] >= 0.0, g
        assert g["pass"] == (g["value"] <= g["threshold"] if g["op"] == "<=" else g["value"] >= g["threshold"])
    assert on_disk["pass"] == all(g["pass"] for g in on_disk["gates"]) == rep["pass"]
    for t in towns.TOWNS:
        for kind in ("single", "multi"):
            row = on_disk["towns"][kind]["towns"][t]
            assert row["episodes"] >= 1 and set(gate.CAR_METRICS) <= set(row["model"]) and "pure_pursuit" in row
    assert on_disk["timing"]["wall_s"] > 0 and on_disk["timing"]["cpu_s"] > 0
    lists = json.loads((tmp_path / "lists.json").read_text())
    assert len(lists["indist_segments"]["8s"]) == on_disk["dataset"]["segments_8s"] > 0
    md = (tmp_path / "gate.md").read_text()
    assert "QUICK" in md and md.count("| PASS |") + md.count("| FAIL |") == len(gate.GATES)
    # the SUMO part: one run per seed (two in quick sizes), the gate on the mean per run
    su = on_disk["sumo"]
    assert su["seeds"] == [1, 2] and [r["seed"] for r in su["runs"]] == [1, 2]
    g = {g["id"]: g for g in on_disk["gates"]}
    assert g["sumo_collisions"]["value"] == sum(r["sumo_collisions"] for r in su["runs"]) / 2
    assert g["sumo_route_end"]["n"] == sum(r["citra_vehicles"] for r in su["runs"])
    assert (tmp_path / "sumo_report.txt").exists() and (tmp_path / "sumo_report_seed2.txt").exists()
    # --update runs one part again and keeps the others
    up = gate.run_gate(FIXTURE_MODEL, tmp_path, quick=True, procs=1, parts=("sumo",), update=True)
    assert up["updated_parts"] == ["sumo"] and up["towns"] == on_disk["towns"]
    assert json.loads((tmp_path / "lists.json").read_text()) == lists      # the other parts' lists kept
    assert [x["value"] for x in up["gates"] if not x["id"].startswith("sumo")] == \
        [x["value"] for x in on_disk["gates"] if not x["id"].startswith("sumo")]
    with pytest.raises(ValueError, match="another model"):
        gate.run_gate(ROOT / "onnx/models/default.onnx", tmp_path, quick=True, procs=1, parts=("sumo",), update=True)
    # the same run again gives the same numbers (fixed seeds, common random numbers)
    rep2 = gate.run_gate(FIXTURE_MODEL, tmp_path / "again", quick=True, procs=1, parts=("towns",))
    assert [g["value"] for g in rep2["gates"] if g["id"].startswith("towns")] == \
        [g["value"] for g in on_disk["gates"] if g["id"].startswith("towns")]


def test_tde_episode_with_an_ego_policy(lib):
    """The harness takes a policy for the ego (an RL agent's row beside the
    model's): the ego becomes a host-action agent driven by the policy's
    actions through the library's kinematics; the policy sees the ego's
    birdview with its current waypoint drawn, and its speed."""
    cases = ood.load_cases()
    m, lanes, program = ood.load_env(lib, {"maps": "lanelet2"}, cases["locations"][1])
    init = ood.make_init_lanelet2(cases, 1, 1, False, lanes, seed=0)     # starts on the road at ~6 m/s
    lights = program.states(ood.EPISODE_STEPS, np.random.default_rng(0))
    model = lib.load_model(FIXTURE_MODEL)
    seen = []

    def brake(obs):
        seen.append(obs)
        return -model.info.max_deceleration, 0.0

    ep = ood.run_episode(model, m, init, 1, "W", lights=lights, ego_policy=brake)
    wp = capi.citra.Raster.standard().channels.index("waypoint")
    assert len(seen) == ep["steps"] >= 1
    assert seen[0]["birdview"].shape == tuple(model.info.raster.shape) and seen[0]["birdview"][wp].max() > 0
    v0 = float(init["ego"]["state"][3])
    assert seen[0]["speed"][0] == pytest.approx(min(v0, model.info.max_speed), abs=1e-5)
    # full braking: the speed the policy sees falls by max_deceleration * dt per step until the car stands
    speeds = [float(o["speed"][0]) for o in seen]
    assert ep["steps"] == ood.EPISODE_STEPS and ep["termination"] is None and v0 > 2.0
    assert all(b <= a + 1e-6 for a, b in zip(speeds, speeds[1:])) and speeds[-1] == 0.0
    assert speeds[1] == pytest.approx(v0 - 0.8, abs=1e-3) and speeds[2] == pytest.approx(v0 - 1.6, abs=1e-3)
    with pytest.raises(ValueError, match="ppo:PATH"):
        ood.load_ego_policy("policy.zip", model.info)


def test_a_saved_sb3_policy_acts_in_the_library_units(tmp_path, lib):
    """load_ego_policy maps a stable-baselines3 policy trained behind
    RescaleAction([-1, 1]) back to the library's action bounds."""
    pytest.importorskip("stable_baselines3")
    import gymnasium as gym
    from stable_baselines3 import PPO
    import citra.gym as cg
    env = gym.wrappers.RescaleAction(cg.WaypointSuiteEnv("validation", cases=[4], model=str(FIXTURE_MODEL)),
                                     np.full(2, -1.0, np.float32), np.full(2, 1.0, np.float32))
    agent = PPO("MultiInputPolicy", env, n_steps=8, batch_size=8, seed=0, device="cpu")
    agent.save(tmp_path / "ppo.zip")
    obs, _ = env.reset(seed=3)
    info = env.unwrapped.limits
    policy = ood.load_ego_policy(f"ppo:{tmp_path / 'ppo.zip'}", info)
    acc, steer = policy(obs)
    unit, _ = agent.predict(obs, deterministic=True)
    unit = np.clip(unit, -1, 1)
    want_acc = -info.max_deceleration + 0.5 * (unit[0] + 1) * (info.max_acceleration + info.max_deceleration)
    assert acc == pytest.approx(want_acc, abs=1e-4) and steer == pytest.approx(unit[1] * info.max_steering, abs=1e-4)
    env.close()
