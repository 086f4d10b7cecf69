"""Host-action agents from Python: the host gives acceleration and steering,
the library integrates them with its kinematics and the model's limits."""
import math

import numpy as np
import pytest

import citra
from citra import CitraError, ControlMode, Status

ACTION = ControlMode.HOST_ACTION
EAST = (20.0, 58.4, 0.0, 5.0)          # the eastbound lane of tiny.net.xml, before the junction


def bicycle(state, acc, steer, lr, dt=0.1, max_speed=40.0):
    """src/kinematics.rs, written out again: the step the library must apply."""
    x, y, h, v = state
    v = min(max(v + acc * dt, 0.0), max_speed)
    return (x + v * math.cos(h + steer) * dt, y + v * math.sin(h + steer) * dt,
            h + v / lr * math.sin(steer) * dt, v)


def test_the_step_integrates_the_clamped_action(junction, fixture_model):
    info = fixture_model.info
    body = (4.6, 1.9, 1.7)
    with citra.Scene(junction, fixture_model, seed=1) as sc:
        a = sc.add_agent(EAST, body=body, mode=ACTION)
        assert sc.agent(a).mode == ACTION and sc.action(a) == (0.0, 0.0)
        want = EAST
        for acc, steer in [(1.0, 0.02), (50.0, -4.0), (-2.0, 0.0)]:
            sc.set_action(a, acc, steer)
            ca = min(max(acc, -info.max_deceleration), info.max_acceleration)
            cs = min(max(steer, -info.max_steering), info.max_steering)
            assert sc.action(a) == (ca, cs)
            sc.step()
            want = bicycle(want, ca, cs, body[2], max_speed=info.max_speed)
            assert np.allclose(tuple(sc.agent(a).state), want, atol=1e-9)


def test_bad_actions_are_refused(junction, fixture_model):
    with citra.Scene(junction, fixture_model, seed=2) as sc:
        a = sc.add_agent(EAST, mode=ACTION)
        m = sc.add_agent((20.0, 61.6, math.pi, 5.0))
        sc.set_action(a, 1.0, 0.1)
        with pytest.raises(CitraError) as e:
            sc.set_action(a, float("nan"), 0.0)
        assert e.value.status == Status.INVALID_ARGUMENT
        with pytest.raises(CitraError) as e:
            sc.set_action(m, 1.0, 0.0)
        assert e.value.status == Status.INVALID_ARGUMENT and "model-driven" in e.value.message
        with pytest.raises(CitraError) as e:
            sc.action(999)
        assert e.value.status == Status.NOT_FOUND
        with pytest.raises(CitraError):
            sc.set_actions([a, m], [[0.0, 0.0], [0.0, 0.0]])
        with pytest.raises(CitraError):
            sc.set_actions([a], [[0.0, 0.0], [0.0, 0.0]])
        assert sc.action(a) == (1.0, 0.1), "nothing changed"
        b = sc.add_agent((30.0, 58.4, 0.0, 5.0), mode=ControlMode.HOST)
        sc.set_control_mode(b, ACTION)
        sc.set_actions(np.array([a, b], dtype=np.uint64), np.array([[-1.0, 0.0], [2.0, 0.0]]))
        assert sc.action(a) == (-1.0, 0.0) and sc.action(b) == (2.0, 0.0)
