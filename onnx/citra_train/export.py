"""ONNX export of one model step with the runtime's contract (src/model/spec.rs).

`export_onnx` writes a single-file ONNX graph (legacy exporter, opset 17,
dynamic batch) with the `citra.spec` metadata; `check_export` runs it with
Python onnxruntime next to torch; `bench` times it (1 thread, batch 100).
"""
from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import numpy as np
import onnx
import torch

from citra import contract

from .model import Core, StepModel
from .render import CHANNELS, EGO_COL, EGO_ROW, HEIGHT, METERS_PER_PIXEL, WIDTH, ROOT

# The runtime's contract (citra_contract_json): input and output names in
# order, the metadata's format, version and key, dt and the waypoint radius.
CONTRACT = contract()
INPUTS = [i["name"] for i in CONTRACT["inputs"]]
OUTPUTS = [o["name"] for o in CONTRACT["outputs"]]
METADATA_KEY = CONTRACT["metadata_key"]


def source_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True)
        return out.stdout.strip()
    except Exception:
        return "unknown"


def make_spec(core: Core, variant: str, training_data: str, commit: str | None = None, training: dict | None = None) -> dict:
    c = core.cfg
    if len(c.channels(CHANNELS)) != c.in_channels or core.conv1.in_channels != c.in_channels:
        raise ValueError(f"the model config lists {len(c.channels(CHANNELS))} planes, in_channels {c.in_channels}, "
                         f"conv1 takes {core.conv1.in_channels}")
    return {
        "format": CONTRACT["format"], "version": CONTRACT["version"],
        "raster": {"width": WIDTH, "height": HEIGHT, "meters_per_pixel": METERS_PER_PIXEL,
                   "ego_col": EGO_COL, "ego_row": EGO_ROW, "channels": c.channels(CHANNELS)},
        "dt": CONTRACT["dt"], "waypoint_radius": CONTRACT["waypoint_radius"],
        "kinematics": {"max_acceleration": c.max_acceleration, "max_deceleration": c.max_deceleration,
                       "max_steering": c.max_steering, "max_speed": c.max_speed},
        "recurrent_size": c.recurrent, "latent_size": c.latent, "variant": variant,
        "training_data": training_data, "source_commit": commit if commit is not None else source_commit(),
        # steps, segments seen, recipe, dataset manifest hash, phases (train.training_record)
        "training": training or {},
    }


def example_inputs(core: Core, n=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    c = core.cfg
    bv = (torch.rand(n, c.in_channels, HEIGHT, WIDTH, generator=g) > 0.8).float()
    h = torch.randn(n, c.recurrent, generator=g) * 0.3
    z = torch.randn(n, c.latent, generator=g)
    v = torch.rand(n, 1, generator=g) * 15
    ts = torch.rand(n, 1, generator=g) * 15
    m = (torch.arange(n) % 2 == 0).float()[:, None]
    return bv, h, z, v, ts, m


def export_onnx(core: Core, path, spec: dict):
    core = core.eval()
    sm = StepModel(core).eval()
    args = example_inputs(core)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.onnx")
    with torch.no_grad():
        torch.onnx.export(sm, args, str(tmp), input_names=INPUTS, output_names=OUTPUTS,
                          dynamic_axes={k: {0: "N"} for k in INPUTS + OUTPUTS},
                          opset_version=17, dynamo=False, do_constant_folding=True)
    m = onnx.load(str(tmp))
    # only the exported (prior) path is in the graph; drop any stray metadata
    del m.metadata_props[:]
    p = m.metadata_props.add()
    p.key, p.value = METADATA_KEY, json.dumps(spec)
    m.producer_name = "control-itra onnx/citra_train"
    onnx.checker.check_model(m)
    onnx.save(m, str(path))
    tmp.unlink()
    return path


def ort_session(path, threads=1):
    import onnxruntime as ort
    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])


def check_export(core: Core, path, n=7, seed=1, tol=1e-4) -> float:
    """Max |torch - onnxruntime| over both outputs, on random inputs with masked
    and unmasked target speeds. Raises if above tol or the contract differs."""
    sess = ort_session(path)
    names = [i.name for i in sess.get_inputs()]
    outs = [o.name for o in sess.get_outputs()]
    assert names == INPUTS, names
    assert outs == OUTPUTS, outs
    for i in sess.get_inputs() + sess.get_outputs():
        assert i.type == "tensor(float)", (i.name, i.type)
        assert not isinstance(i.shape[0], int), (i.name, i.shape)
    meta = sess.get_modelmeta().custom_metadata_map
    spec = json.loads(meta[METADATA_KEY])
    assert spec["recurrent_size"] == core.cfg.recurrent and spec["latent_size"] == core.cfg.latent
    args = example_inputs(core, n, seed)
    with torch.no_grad():
        ta, th = StepModel(core.eval())(*args)
    feed = {k: v.numpy() for k, v in zip(INPUTS, args)}
    oa, oh = sess.run(OUTPUTS, feed)
    err = max(float(np.abs(oa - ta.numpy()).max()), float(np.abs(oh - th.numpy()).max()))
    if err > tol:
        raise RuntimeError(f"{path}: onnxruntime differs from torch by {err}")
    return err


def bench(path, batch=100, reps=30, threads=1, seed=0) -> dict:
    """Median time of one step for `batch` agents (onnxruntime, `threads` intra-op threads)."""
    sess = ort_session(path, threads)
    spec = json.loads(sess.get_modelmeta().custom_metadata_map[METADATA_KEY])
    rng = np.random.default_rng(seed)
    R, Z = spec["recurrent_size"], spec["latent_size"]
    feed = {
        "birdview": (rng.random((batch, len(spec["raster"]["channels"]), HEIGHT, WIDTH)) > 0.8).astype(np.float32),
        "recurrent_state": rng.normal(0, 0.3, (batch, R)).astype(np.float32),
        "latent_noise": rng.normal(size=(batch, Z)).astype(np.float32),
        "speed": (rng.random((batch, 1)) * 15).astype(np.float32),
        "target_speed": (rng.random((batch, 1)) * 15).astype(np.float32),
        "target_speed_mask": (rng.random((batch, 1)) > 0.5).astype(np.float32),
    }
    for _ in range(5):
        sess.run(OUTPUTS, feed)
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        sess.run(OUTPUTS, feed)
        ts.append(time.perf_counter() - t0)
    med = float(np.median(ts))
    return {"batch": batch, "threads": threads, "median_ms": med * 1e3, "us_per_agent": med * 1e6 / batch,
            "min_ms": float(np.min(ts)) * 1e3}
