"""A scene applies its model's dt, waypoint radius and target-speed tolerance
(from the model's metadata); a scene without a model applies the contract's
defaults, which citra.contract() reports."""
from conftest import BAD_MODELS

import citra

COARSE = BAD_MODELS / "dt0.2_radius3.onnx"   # the fixture controller with dt 0.2 s, radius 3 m, tolerance 0.5 m/s


def test_defaults_are_the_contracts(junction, fixture_model):
    c = citra.contract()
    want = citra.StepRules(c["dt"], c["waypoint_radius"], c["target_speed_tolerance"])
    with citra.Scene(junction, fixture_model) as sc:
        assert sc.step_rules == want
    with citra.Scene(junction) as sc:                       # render-only
        assert sc.step_rules == want
    for name, (lo, hi) in c["model_step_rule_bounds"].items():
        assert lo <= c[name] <= hi, name


def test_a_models_metadata_sets_the_rules(junction):
    model = citra.Model.load(COARSE)
    with citra.Scene(junction, model, seed=3) as sc:
        assert sc.step_rules == citra.StepRules(0.2, 3.0, 0.5)
        a = sc.add_agent((30.0, 58.4, 0.0, 8.0), mode=citra.ControlMode.HOST)
        sc.set_waypoints(a, [(32.5, 58.4), (90.0, 58.4)])    # 2.5 m ahead: inside 3 m, outside the default 2 m
        sc.step()
        assert sc.agent(a).waypoints_reached == 1
