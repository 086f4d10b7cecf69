"""Step events (Scene.events): each kind at the step it happens, infractions
at their first step only, the kinds a scene records, and the growable
structs' sizes as the binding passes them."""
import ctypes as C

import pytest

import citra
from citra import ControlMode, EventKind, LightState

HOST = ControlMode.HOST


@pytest.fixture
def road(lib_available) -> citra.Map:
    """A straight road (y from -7 to 7) with a stop line at x = -8 for eastbound traffic, light "west"."""
    return citra.Map.from_geometry([[(-200, -7), (200, -7), (200, 7), (-200, 7)]],
                                   stop_lines=[citra.StopLine((-8, -7), (-8, 0), (1, 0), "west")])


def test_no_events_before_the_first_step(road):
    with citra.Scene(road) as sc:
        sc.add_agent((-100.0, -30.0, 0.0, 0.0), mode=HOST)
        assert sc.events() == []
        sc.step()
        assert sc.events() == [citra.Event(1, 1, EventKind.OFF_ROAD, 0, 0)]


def test_a_collision_is_one_event_per_agent_at_its_first_step(road):
    with citra.Scene(road) as sc:
        a = sc.add_agent((-100.0, -3.5, 0.0, 0.0), mode=HOST)
        b = sc.add_agent((-80.0, -3.5, 0.0, 0.0), mode=HOST)
        seen = []
        for k in range(1, 9):
            sc.set_agent_state(b, (-97.0 if 3 <= k <= 5 or k >= 7 else -80.0, -3.5, 0.0, 0.0))
            sc.step()
            seen += [(e.step, e.agent, e.kind, e.other_agent) for e in sc.events()]
        c = EventKind.COLLISION
        assert seen == [(3, a, c, b), (3, b, c, a), (7, a, c, b), (7, b, c, a)]
        r = sc.agent(a)
        assert (r.collision_events, r.collision_steps, r.collision) == (2, 5, True)


def test_off_road_red_light_waypoints_and_target_speed(road):
    with citra.Scene(road) as sc:
        sc.set_light_state("west", LightState.RED)
        car = sc.add_agent((-20.0, -3.5, 0.0, 5.0), mode=HOST)
        sc.set_waypoints(car, [(-13.0, -3.5), (-12.0, -3.5)])
        sc.set_target_speed(car, 8.0)
        drifter = sc.add_agent((50.0, 0.0, 0.0, 0.0), mode=HOST)
        got = []
        for k in range(1, 13):
            sc.set_agent_state(car, (-20.0 + k, -3.5, 0.0, 8.0 if k >= 4 else 5.0))
            sc.set_agent_state(drifter, (50.0, -20.0 if k in (2, 3, 6) else 0.0, 0.0, 0.0))
            sc.step()
            got += [(e.step, e.agent, e.kind, e.index) for e in sc.events()]
        assert got == [
            (2, drifter, EventKind.OFF_ROAD, 0),
            (4, car, EventKind.TARGET_SPEED_REACHED, 0),
            (5, car, EventKind.WAYPOINT_REACHED, 0),
            (6, car, EventKind.WAYPOINT_REACHED, 1),
            (6, drifter, EventKind.OFF_ROAD, 0),
            (10, car, EventKind.RED_LIGHT, road.light_ids.index("west")),
        ]
        assert sc.agent(drifter).off_road_events == 2 and sc.agent(drifter).off_road_steps == 3


def test_a_scene_records_only_the_kinds_asked_for(road):
    with citra.Scene(road, record_events=[EventKind.COLLISION]) as sc:
        sc.add_agent((-100.0, -30.0, 0.0, 0.0), mode=HOST)
        sc.add_agent((-97.0, -30.0, 0.0, 0.0), mode=HOST)
        sc.step()
        assert [e.kind for e in sc.events()] == [EventKind.COLLISION] * 2
    with citra.Scene(road, record_events=[]) as sc:
        sc.add_agent((-100.0, -30.0, 0.0, 0.0), mode=HOST)
        sc.step()
        assert sc.events() == []


def test_events_of_a_model_scene_carry_their_step(road, fixture_model):
    with citra.Scene(road, fixture_model, seed=1) as sc:
        a = sc.add_agent((-60.0, -3.5, 0.0, 8.0))
        sc.set_waypoints(a, [(-40.0, -3.5), (-20.0, -3.5)])
        reached = []
        for _ in range(60):
            sc.step()
            reached += [(e.step, e.index) for e in sc.events() if e.kind == EventKind.WAYPOINT_REACHED]
            assert all(e.step == sc.steps for e in sc.events())
        assert [i for _, i in reached] == [0, 1] and reached[0][0] < reached[1][0]
        assert sc.agent(a).waypoints_reached == 2


def test_sized_structs_carry_their_size(road, fixture_model):
    with citra.Scene(road, fixture_model) as sc:
        a = sc.add_agent((-60.0, -3.5, 0.0, 8.0), body=(4.0, 1.8, 1.2))
        sc.step()
        reps = sc.agent_reports()
        assert reps["size"].tolist() == [C.sizeof(citra._cdefs.citra_agent_report)]
        assert sc.agent(a).collision_events == 0
        assert citra.AgentBody.default() == (4.5, 1.9, 1.4)
