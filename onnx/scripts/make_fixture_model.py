"""Builds the fixture models the runtime's tests use, with the `onnx` package
(no torch): small graphs that honour the model contract exactly (read from
the library, citra.contract()), plus deliberately broken variants.

The fixture is a hand-made controller, not a learned model: it keeps a speed
(the target speed when given, 8 m/s otherwise) and steers towards the
waypoint disc in its birdview, so that waypoint and target-speed tests mean
something. A small random convolution stack and recurrent update use every
input, so batching and shapes are exercised like a real network.

    python onnx/scripts/make_fixture_model.py        # writes the files below

Outputs: onnx/models/fixture.onnx, tests/fixtures/models/{bad_dt,missing_input,
nan_output,fixed_batch}.onnx, and tests/fixtures/models/dt0.2_radius3.onnx: the
fixture with other step rules in its metadata (dt 0.2 s, waypoint radius 3 m,
target-speed tolerance 0.5 m/s), which scenes must apply instead of the
defaults (tests/step_rules.rs).
"""
import json
import os
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "python"))
from citra import contract  # noqa: E402

CONTRACT = contract()
RASTER = CONTRACT["standard_raster"]
CHANNELS = RASTER["channels"]
W, H = RASTER["width"], RASTER["height"]
EGO_COL, EGO_ROW = RASTER["ego_col"], RASTER["ego_row"]
DT = CONTRACT["dt"]
R = 32  # recurrent size
Z = 4   # latent size
CRUISE = 8.0  # m/s without a target speed


def spec(dt=DT, variant="fixture", waypoint_radius=None, target_speed_tolerance=None):
    s = {
        "format": CONTRACT["format"], "version": CONTRACT["version"],
        "raster": {"width": W, "height": H, "meters_per_pixel": RASTER["meters_per_pixel"], "ego_col": EGO_COL,
                   "ego_row": EGO_ROW, "channels": CHANNELS},
        "dt": dt, "waypoint_radius": CONTRACT["waypoint_radius"] if waypoint_radius is None else waypoint_radius,
        "kinematics": {"max_acceleration": 4.0, "max_deceleration": 8.0,
                       "max_steering": 0.5, "max_speed": 40.0},
        "recurrent_size": R, "latent_size": Z, "variant": variant,
        "training_data": "none (hand-made fixture)", "source_commit": "n/a",
    }
    if target_speed_tolerance is not None:
        s["target_speed_tolerance"] = target_speed_tolerance
    return s


def build(dt=DT, drop_input=None, nan_output=False, fixed_batch=False, waypoint_radius=None, target_speed_tolerance=None):
    rng = np.random.default_rng(7)
    batch = 1 if fixed_batch else "N"
    f32 = TensorProto.FLOAT
    # The contract's input and output table, its symbolic sizes filled in.
    dims = {"N": batch, "C": len(CHANNELS), "H": H, "W": W, "R": R, "Z": Z}

    def value_infos(table):
        return [helper.make_tensor_value_info(t["name"], f32, [dims.get(d, d) for d in t["shape"]]) for t in table]

    inputs = value_infos(CONTRACT["inputs"])
    outputs = value_infos(CONTRACT["outputs"])
    init = []

    def const(name, arr):
        init.append(numpy_helper.from_array(np.asarray(arr, dtype=np.float32), name))
        return name

    def const_i64(name, arr):
        init.append(numpy_helper.from_array(np.asarray(arr, dtype=np.int64), name))
        return name

    n = []
    # Random conv features of the whole birdview (exercise every channel).
    const("conv1_w", rng.normal(0, 0.1, (8, len(CHANNELS), 4, 4)))
    const("conv2_w", rng.normal(0, 0.1, (16, 8, 4, 4)))
    n.append(helper.make_node("Conv", ["birdview", "conv1_w"], ["c1"], strides=[4, 4]))
    n.append(helper.make_node("Relu", ["c1"], ["r1"]))
    n.append(helper.make_node("Conv", ["r1", "conv2_w"], ["c2"], strides=[4, 4]))
    n.append(helper.make_node("Relu", ["c2"], ["r2"]))
    n.append(helper.make_node("Flatten", ["r2"], ["feat"], axis=1))
    # Recurrent update: h' = tanh(feat U + h V).
    const("U", rng.normal(0, 0.05, (256, R)))
    const("V", rng.normal(0, 0.3, (R, R)))
    n.append(helper.make_node("MatMul", ["feat", "U"], ["fu"]))
    n.append(helper.make_node("MatMul", ["recurrent_state", "V"], ["hv"]))
    n.append(helper.make_node("Add", ["fu", "hv"], ["pre_h"]))
    n.append(helper.make_node("Tanh", ["pre_h"], ["next_h"]))
    # Speed keeping: a = 0.8 (v* - v) + 0.05 z0 + 0.01 mean(h'), v* = mask ts + (1-mask) cruise.
    const("one", [1.0])
    const("cruise", [CRUISE])
    n.append(helper.make_node("Sub", ["one", "target_speed_mask"], ["inv_mask"]))
    n.append(helper.make_node("Mul", ["target_speed_mask", "target_speed"], ["ts_part"]))
    n.append(helper.make_node("Mul", ["inv_mask", "cruise"], ["cruise_part"]))
    n.append(helper.make_node("Add", ["ts_part", "cruise_part"], ["v_star"]))
    n.append(helper.make_node("Sub", ["v_star", "speed"], ["dv"]))
    const("k_speed", [0.8])
    n.append(helper.make_node("Mul", ["dv", "k_speed"], ["acc_p"]))
    const_i64("z0_start", [0]); const_i64("z0_end", [1]); const_i64("ax1", [1])
    n.append(helper.make_node("Slice", ["latent_noise", "z0_start", "z0_end", "ax1"], ["z0"]))
    const("k_noise", [0.05])
    n.append(helper.make_node("Mul", ["z0", "k_noise"], ["acc_n"]))
    n.append(helper.make_node("ReduceMean", ["next_h"], ["h_mean"], axes=[1], keepdims=1))
    const("k_h", [0.01])
    n.append(helper.make_node("Mul", ["h_mean", "k_h"], ["acc_h"]))
    n.append(helper.make_node("Add", ["acc_p", "acc_n"], ["acc_pn"]))
    n.append(helper.make_node("Add", ["acc_pn", "acc_h"], ["acc"]))
    # Steering towards the waypoint disc's lateral offset (pixels left of the ego).
    wp = CHANNELS.index("waypoint")
    const_i64("wp_start", [wp]); const_i64("wp_end", [wp + 1])
    n.append(helper.make_node("Slice", ["birdview", "wp_start", "wp_end", "ax1"], ["wp"]))
    cols = (EGO_COL - (np.arange(W) + 0.5)).reshape(1, 1, 1, W)
    const("col_left", cols)
    n.append(helper.make_node("Mul", ["wp", "col_left"], ["wp_left"]))
    const_i64("axes123", [1, 2, 3])
    n.append(helper.make_node("ReduceSum", ["wp_left", "axes123"], ["left_sum"], keepdims=1))
    n.append(helper.make_node("ReduceSum", ["wp", "axes123"], ["wp_sum"], keepdims=1))
    const("eps", [1e-3])
    n.append(helper.make_node("Add", ["wp_sum", "eps"], ["wp_den"]))
    n.append(helper.make_node("Div", ["left_sum", "wp_den"], ["lateral"]))
    n.append(helper.make_node("Reshape", ["lateral", "shape_n1"], ["lateral2"]))
    const_i64("shape_n1", [-1, 1])
    const("k_steer", [0.08])
    n.append(helper.make_node("Mul", ["lateral2", "k_steer"], ["steer_raw"]))
    n.append(helper.make_node("Tanh", ["steer_raw"], ["steer_t"]))
    const("steer_scale", [0.4])
    n.append(helper.make_node("Mul", ["steer_t", "steer_scale"], ["steer"]))
    n.append(helper.make_node("Concat", ["acc", "steer"], ["action_raw"], axis=1))
    if nan_output:
        const("nan", [float("nan")])
        n.append(helper.make_node("Mul", ["action_raw", "nan"], ["action"]))
    else:
        n.append(helper.make_node("Identity", ["action_raw"], ["action"]))
    n.append(helper.make_node("Identity", ["next_h"], ["next_recurrent_state"]))

    if drop_input:
        # Replace the dropped input by a constant so the graph stays valid.
        inputs = [i for i in inputs if i.name != drop_input]
        n.insert(0, helper.make_node("Constant", [], [drop_input],
                                     value=numpy_helper.from_array(np.zeros((1, 1), np.float32))))
    graph = helper.make_graph(n, "citra_fixture", inputs, outputs, init)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], producer_name="citra-fixture")
    model.ir_version = 8
    helper.set_model_props(model, {CONTRACT["metadata_key"]: json.dumps(spec(dt=dt, waypoint_radius=waypoint_radius,
                                                                            target_speed_tolerance=target_speed_tolerance))})
    onnx.checker.check_model(model)
    return model


def main():
    out_models = os.path.join(ROOT, "onnx", "models")
    out_bad = os.path.join(ROOT, "tests", "fixtures", "models")
    os.makedirs(out_models, exist_ok=True)
    os.makedirs(out_bad, exist_ok=True)
    onnx.save(build(), os.path.join(out_models, "fixture.onnx"))
    # Beyond the bounds a model may set dt within (the contract's model_step_rule_bounds).
    onnx.save(build(dt=CONTRACT["model_step_rule_bounds"]["dt"][1] * 2.5), os.path.join(out_bad, "bad_dt.onnx"))
    onnx.save(build(dt=0.2, waypoint_radius=3.0, target_speed_tolerance=0.5), os.path.join(out_bad, "dt0.2_radius3.onnx"))
    onnx.save(build(drop_input="target_speed_mask"), os.path.join(out_bad, "missing_input.onnx"))
    onnx.save(build(nan_output=True), os.path.join(out_bad, "nan_output.onnx"))
    onnx.save(build(fixed_batch=True), os.path.join(out_bad, "fixed_batch.onnx"))
    print("wrote fixture models")


if __name__ == "__main__":
    main()
