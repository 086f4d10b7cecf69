"""citra.sumo: the co-simulation helper over traci, on a small generated grid
(the eclipse-sumo wheel: netgenerate, randomTrips, the sumo binary, traci)."""
import contextlib
import os
import subprocess
import sys

import pytest

import citra
from citra import sumo as cs


@pytest.fixture(scope="module")
def scenario(tmp_path_factory, lib_available):
    try:
        import sumo as wheel
    except ImportError:
        pytest.skip("the eclipse-sumo wheel is not installed")
    home = os.path.dirname(wheel.__file__)
    env = dict(os.environ, SUMO_HOME=home)
    d = tmp_path_factory.mktemp("sumo")
    subprocess.run([os.path.join(home, "bin", "netgenerate"), "--grid", "--grid.number", "2", "--grid.length", "120",
                    "--grid.attach-length", "80", "--default.lanenumber", "2", "--default-junction-type",
                    "traffic_light", "--no-turnarounds", "true", "--seed", "1", "-o", str(d / "g.net.xml")],
                   check=True, capture_output=True, env=env)
    subprocess.run([sys.executable, os.path.join(home, "tools", "randomTrips.py"), "-n", str(d / "g.net.xml"),
                    "-r", str(d / "g.rou.xml"), "-o", str(d / "g.trips.xml"), "--seed", "3", "--end", "40",
                    "--period", "2", "--fringe-factor", "100", "--min-distance", "150", "--validate"],
                   check=True, capture_output=True, env=env)
    return home, d


@contextlib.contextmanager
def _sumo(scenario, label, step="0.1"):
    """A SUMO run of the scenario over traci, closed on leaving."""
    home, d = scenario
    traci = cs.import_traci()
    traci.start([os.path.join(home, "bin", "sumo"), "-n", str(d / "g.net.xml"), "-r", str(d / "g.rou.xml"),
                 "--step-length", step, "--no-step-log", "true", "--no-warnings", "true",
                 "--collision.action", "warn"], label=label)
    conn = traci.getConnection(label)
    try:
        yield conn
    finally:
        conn.close()


def test_stable_hash_matches_the_cpp_component():
    # citra::sumo's FNV-1a + finaliser (sumo/cosim.cpp): at share 0.5, seed 1, the C++
    # component takes 27 of make test-sumo's 60 vehicles (ids "0".."59"); so does this one.
    picked = [i for i in range(60) if (cs.stable_hash(str(i), 1) >> 11) / float(1 << 53) < 0.5]
    assert len(picked) == 27
    assert cs.stable_hash("veh0", 1) != cs.stable_hash("veh0", 2)
    x, y, h, v = cs.state_from_sumo(10.0, 20.0, 90.0, 5.0, 4.0)  # facing east: centre 2 m west of the bumper
    assert (round(x, 9), round(y, 9), round(h, 9), v) == (8.0, 20.0, 0.0, 5.0)
    fx, fy, a = cs.front_from_state((x, y, h), 4.0)
    assert (round(fx, 9), round(fy, 9), round(a, 9)) == (10.0, 20.0, 90.0)


def test_cosim_over_traci(scenario):
    with _sumo(scenario, "cosim") as conn:
        sim = cs.CoSim(conn, select=cs.Selection(share=0.5), seed=1)
        assert sim.substeps == 1 and len(sim.map.light_ids) > 0
        backs = []
        sim.on_hand_back = lambda vid, why: backs.append((vid, why))
        taken = None
        # Until a driven car has reached its route's end (the trips are 150 m or more; 40 s of
        # insertions): a few hundred steps, at most 1500.
        for i in range(1500):
            if i >= 400 and sim.stats.citra_reached_end > 0:
                break
            sim.step()
            for vid in sim.driven():
                assert conn.vehicle.getParameter(vid, "citra.controlled") == "1"
                assert tuple(conn.vehicle.getColor(vid))[:3] == (255, 0, 255)
            if taken is None and i > 30 and sim.driven():
                taken = sim.driven()[0]
                assert sim.hand_back(taken) and not sim.is_driven(taken)
                assert conn.vehicle.getParameter(taken, "citra.handBack") == "requested"
                assert conn.vehicle.getSpeedMode(taken) != 0
        st = sim.stats
        assert st.citra_vehicles > 0 and st.sumo_vehicles > 0
        assert st.handed_back_requested == 1 and backs[0] == (taken, cs.HandBack.REQUESTED)
        assert st.citra_reached_end > 0 and st.removed_by_sumo == 0
        print(st)


def test_step_length_is_checked(scenario):
    with _sumo(scenario, "bad", step="0.15") as conn:
        with pytest.raises(ValueError, match="step length is 0.15 s"):
            cs.CoSim(conn)
    with _sumo(scenario, "coarse", step="0.2") as conn:
        sim = cs.CoSim(conn, select=cs.Selection(share=1.0))
        assert sim.substeps == 2
        for _ in range(50):
            sim.step()
        assert sim.stats.model_steps == 100


def test_selection_by_param_and_predicate(scenario):
    with _sumo(scenario, "select") as conn:
        asked = []

        def pred(info: cs.VehicleInfo) -> bool:
            asked.append(info.id)
            return int(info.id) % 2 == 0

        sim = cs.CoSim(conn, select=cs.Selection(predicate=pred))
        for _ in range(150):
            sim.step()
        assert asked and all(int(v) % 2 == 0 for v in sim.driven())
        assert citra.LightState.GREEN == cs._light("g", cs.MinorGreen.GREEN)
        assert citra.LightState.YELLOW == cs._light("g", cs.MinorGreen.YELLOW)
        assert citra.LightState.RED == cs._light("r", cs.MinorGreen.GREEN)


def test_a_stop_is_handed_back_before_it_and_the_car_retaken(scenario):
    # A stop added by TraCI on a driven car's route: its waypoints end before the
    # stop and slow down, and it is handed back while SUMO can still brake for
    # the stop (position + brake gap before it: SUMO ends the run otherwise),
    # SUMO stops it, and it is taken again once the stop is done. The C++
    # component's `reroute` case.
    with _sumo(scenario, "stop") as conn:
        sim = cs.CoSim(conn, select=cs.Selection(share=1.0), seed=1)
        backs = []
        sim.on_hand_back = lambda vid, why: backs.append(
            (vid, why, conn.vehicle.getRoadID(vid), conn.vehicle.getLanePosition(vid)))
        car, end_pos, stop_edge = None, 40.0, None
        # 90 s: the car first waits at the red light before the stop's edge (about 40 s
        # in this grid's programme; a model that ran it finished in under 30 s).
        for _ in range(900):
            sim.step()
            if car is None:
                for vid in sim.driven():
                    r, i = conn.vehicle.getRoute(vid), conn.vehicle.getRouteIndex(vid)
                    if 0 <= i and len(r) >= i + 2 and conn.lane.getLength(r[i + 1] + "_0") > 60:
                        conn.vehicle.setStop(vid, r[i + 1], end_pos, 0, 2.0)
                        car, stop_edge = vid, r[i + 1]
                        break
            elif sim.stats.retaken:
                break
        assert car is not None, "no driven car with a long next edge"
        stops = [(vid, edge, pos) for vid, why, edge, pos in backs if why is cs.HandBack.STOP]
        assert [vid for vid, _, _ in stops] == [car]
        assert stops[0][1] != stop_edge or stops[0][2] < end_pos, "handed back before the stop's end position"
        assert sim.stats.handed_back_stop == 1 and sim.stats.retaken == 1 and sim.stats.stops_dropped == 0
