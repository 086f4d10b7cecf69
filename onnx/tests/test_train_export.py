"""Export contract: names, shapes, metadata, torch = onnxruntime, FiLM masking,
action bounds; and the shipped models honour the contract."""
import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "python"))
from citra import contract  # noqa: E402

CONTRACT = contract()
SPEC_KEYS = {"format", "version", "raster", "dt", "waypoint_radius", "kinematics", "recurrent_size",
             "latent_size", "variant", "training_data", "source_commit"}
OPTIONAL_KEYS = {"training"}      # how it was trained (steps, segments, recipe, data hash, phases)


def test_export_roundtrip(tmp_path):
    torch = pytest.importorskip("torch")
    pytest.importorskip("onnxruntime")
    from citra_train.export import check_export, export_onnx, make_spec, ort_session
    from citra_train.model import Core, ModelConfig
    torch.manual_seed(0)
    core = Core(ModelConfig(conv_channels=(4, 8, 8), embed=16, recurrent=12, latent=3, dec_hidden=16,
                            film_hidden=8, post_hidden=8))
    # make FiLM non-trivial so masking is tested
    torch.nn.init.normal_(core.film.fc2.weight, 0, 0.5)
    p = export_onnx(core, tmp_path / "m.onnx", make_spec(core, "test", "unit", "abc"))
    assert check_export(core, p) < 1e-5
    sess = ort_session(p)
    spec = json.loads(sess.get_modelmeta().custom_metadata_map[CONTRACT["metadata_key"]])
    assert set(spec) == SPEC_KEYS | OPTIONAL_KEYS
    assert spec["raster"] == CONTRACT["standard_raster"]           # what the runtime renders
    assert spec["dt"] == CONTRACT["dt"] and spec["waypoint_radius"] == CONTRACT["waypoint_radius"]
    assert spec["format"] == CONTRACT["format"] and spec["version"] == CONTRACT["version"]
    assert spec["recurrent_size"] == 12 and spec["latent_size"] == 3
    rng = np.random.default_rng(0)
    n = 5
    r = CONTRACT["standard_raster"]
    feed = {"birdview": rng.random((n, len(r["channels"]), r["height"], r["width"]), dtype=np.float32),
            "recurrent_state": rng.normal(size=(n, 12)).astype(np.float32),
            "latent_noise": rng.normal(size=(n, 3)).astype(np.float32),
            "speed": np.full((n, 1), 5.0, np.float32), "target_speed": np.full((n, 1), 3.0, np.float32),
            "target_speed_mask": np.zeros((n, 1), np.float32)}
    a0, h0 = sess.run(None, feed)
    feed2 = dict(feed, target_speed=np.full((n, 1), 25.0, np.float32))
    a1, h1 = sess.run(None, feed2)
    assert np.array_equal(a0, a1) and np.array_equal(h0, h1)       # mask 0: the target speed is ignored
    feed3 = dict(feed2, target_speed_mask=np.ones((n, 1), np.float32))
    a2, _ = sess.run(None, feed3)
    assert not np.allclose(a0, a2)                                  # mask 1: it matters
    k = spec["kinematics"]
    big = dict(feed, latent_noise=np.full((n, 3), 50.0, np.float32))
    a3, _ = sess.run(None, big)
    assert (a3[:, 0] <= k["max_acceleration"] + 1e-5).all() and (a3[:, 0] >= -k["max_deceleration"] - 1e-5).all()
    assert (np.abs(a3[:, 1]) <= k["max_steering"] + 1e-5).all()


# the planes each shipped model sees beyond the standard raster's
EXTRA_PLANES = {"itra.onnx": [], "control_itra_last_timestep.onnx": [], "control_itra.onnx": ["oncoming_lanes"],
                "default.onnx": ["oncoming_lanes"]}


@pytest.mark.parametrize("name,variant", [("itra.onnx", "itra"),
                                          ("control_itra_last_timestep.onnx", "control-itra-last-timestep"),
                                          ("control_itra.onnx", "control-itra"),
                                          ("default.onnx", "control-itra")])
def test_shipped_models(name, variant):
    ort = pytest.importorskip("onnxruntime")
    p = ROOT / "onnx/models" / name
    if not p.exists():
        pytest.skip(f"{p} not trained yet")
    assert p.stat().st_size <= 10 * 1024 * 1024
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    sess = ort.InferenceSession(str(p), so, providers=["CPUExecutionProvider"])
    spec = json.loads(sess.get_modelmeta().custom_metadata_map[CONTRACT["metadata_key"]])
    assert SPEC_KEYS <= set(spec) <= SPEC_KEYS | OPTIONAL_KEYS and spec["variant"] == variant
    assert spec["raster"]["channels"] == CONTRACT["standard_raster"]["channels"] + EXTRA_PLANES[name]
    assert set(EXTRA_PLANES[name]) <= set(CONTRACT["channels"])   # planes the renderer draws
    assert [i.name for i in sess.get_inputs()] == [i["name"] for i in CONTRACT["inputs"]]
    assert [o.name for o in sess.get_outputs()] == [o["name"] for o in CONTRACT["outputs"]]


def test_weight_average_follows_its_definition():
    """avg <- d avg + (1 - d) w after each update, starting from the weights."""
    torch = pytest.importorskip("torch")
    from citra_train.model import Core, ModelConfig
    from citra_train.train import WeightAverage
    core = Core(ModelConfig())
    w0 = {k: v.clone() for k, v in core.state_dict().items()}
    avg = WeightAverage(core, 0.75)
    with torch.no_grad():
        for p in core.parameters():
            p.add_(1.0)
    avg.update(core)
    for k, v in core.state_dict().items():
        assert torch.allclose(avg.state_dict()[k], 0.75 * w0[k] + 0.25 * v, atol=1e-6), k
    # resumed from a saved average, it continues from that average
    again = WeightAverage(core, 0.75, avg.state_dict())
    assert all(torch.equal(again.state_dict()[k], avg.state_dict()[k]) for k in w0)


def test_averaged_checkpoints_hold_the_mean_of_their_weight_averages(tmp_path):
    """average_checkpoints.py: the uniform mean of each checkpoint's "ema",
    the inputs listed; checkpoints of another model configuration refused."""
    torch = pytest.importorskip("torch")
    import dataclasses
    from citra_train.model import Core, ModelConfig
    sys.path.insert(0, str(ROOT / "onnx" / "scripts"))
    from average_checkpoints import average
    paths = []
    for k, cfg in enumerate([ModelConfig(), ModelConfig(), dataclasses.replace(ModelConfig(), in_channels=10,
                                                                                extra_channels=("lane_centres",))]):
        torch.manual_seed(k)
        core = Core(cfg)
        paths.append(tmp_path / f"{k}.pt")
        torch.save({"model_cfg": cfg.to_dict(), "model": core.state_dict(), "state": {"step": 100 * k},
                    "recipe": {"ema_decay": 0.9}, "ema": {n: v + 1.0 for n, v in core.state_dict().items()}}, paths[-1])
    out = average(paths[:2])
    a, b = (torch.load(p, weights_only=False)["ema"] for p in paths[:2])
    for n in a:
        assert torch.allclose(out["ema"][n], (a[n] + b[n]) / 2), n
    assert [x["step"] for x in out["averaged_from"]] == [0, 100]
    assert torch.equal(out["model"]["conv1.weight"], torch.load(paths[0], weights_only=False)["model"]["conv1.weight"])
    with pytest.raises(SystemExit, match="model configuration differs"):
        average([paths[0], paths[2]])


def test_quick_training_run_exports_a_model_the_library_runs(tmp_path):
    """train.py --quick end to end (dataset -> closed-loop training ->
    checkpoint -> resume -> export -> onnxruntime parity), then the library
    loads the exported file and drives a car with it."""
    torch = pytest.importorskip("torch")
    from citra_train.train import main
    run = tmp_path / "run"
    s1 = main(["--quick", "--run-dir", str(run), "--steps", "6", "--eval-segments", "0"])
    assert s1["done"] and s1["steps"] == 6 and (run / "ckpt.pt").exists() and s1["onnx_max_abs_err"] < 1e-4
    # the budget raised: the run resumes from its checkpoint and records a
    # second phase, which turns the weight average on
    s2 = main(["--quick", "--run-dir", str(run), "--steps", "10", "--eval-segments", "0", "--ema-decay", "0.5"])
    assert s2["steps"] == 10 and s2["segments"] == 10 * 8
    hist = json.loads((run / "history.json").read_text())
    assert [(p["start_step"], p["end_step"]) for p in hist["phases"]] == [(0, 6), (6, 10)]
    assert not list(run.glob("*.tmp")), "history and checkpoint are written beside and renamed"
    ck = torch.load(run / "ckpt.pt", weights_only=False)
    assert ck["state"]["ema_since"] == 6 and ck["recipe"]["ema_decay"] == 0.5
    assert any(not torch.equal(ck["ema"][k], ck["model"][k]) for k in ck["model"])
    sys.path.insert(0, str(ROOT / "onnx" / "scripts"))
    from export import export_variant
    info = export_variant("control-itra", run / "ckpt.pt", tmp_path / "ema.onnx", weights="ema")
    assert info["max_abs_err_torch_vs_ort"] < 1e-4
    ema_spec = json.loads(__import__("onnx").load(str(tmp_path / "ema.onnx")).metadata_props[0].value)
    assert ema_spec["training"]["weights"].startswith("ema (decay 0.5, since step 6)")
    # a mean of checkpoints' averages exports and says what it is
    from average_checkpoints import average
    torch.save(average([run / "ckpt.pt", run / "ckpt.pt"]), tmp_path / "soup.pt")
    info = export_variant("control-itra", tmp_path / "soup.pt", tmp_path / "soup.onnx", weights="ema")
    soup_spec = json.loads(__import__("onnx").load(str(tmp_path / "soup.onnx")).metadata_props[0].value)
    assert soup_spec["training"]["weights"].startswith("mean of 2 checkpoints' ema")
    assert [a["step"] for a in soup_spec["training"]["averaged_from"]] == [10, 10]
    from citra_eval import capi
    lib = capi.Citra()
    model = lib.load_model(run / "control_itra.onnx")
    m = lib.load_map(ROOT / "tests/fixtures/maps/tiny.net.xml")
    sc = capi.Scene(model, m, seed=1)
    aid = sc.add_agent((4.5, 2.0, 1.4), (0.0, 0.0, 0.0, 3.0), 0)
    for _ in range(5):
        sc.step()
    assert np.isfinite(np.array([sc.report(aid).state.x, sc.report(aid).state.y])).all()
    spec = json.loads(__import__("onnx").load(str(run / "control_itra.onnx")).metadata_props[0].value)
    assert spec["training"]["steps"] == 10 and spec["training"]["segments_seen"] == 80
    assert len(spec["training"]["manifest_sha256_16"]) == 16


def test_a_run_resumed_with_lane_centres_widens_trains_and_exports_the_plane(tmp_path):
    """--lane-centres 1 on a checkpoint trained without the plane: conv1 is
    widened, training goes on with the plane rendered by libcitra, the export
    lists it last, the library steps a car with it; the plane cannot be
    dropped again."""
    torch = pytest.importorskip("torch")
    from citra_train.train import main
    run = tmp_path / "run"
    main(["--quick", "--run-dir", str(run), "--steps", "4", "--eval-segments", "0", "--no-export"])
    s = main(["--quick", "--run-dir", str(run), "--steps", "8", "--eval-segments", "0", "--lane-centres", "1"])
    assert s["steps"] == 8 and s["onnx_max_abs_err"] < 1e-4
    ck = torch.load(run / "ckpt.pt", weights_only=False)
    assert ck["model_cfg"]["extra_channels"] == ["lane_centres"] and ck["model"]["conv1.weight"].shape[1] == 10
    assert float(ck["model"]["conv1.weight"][:, 9].abs().sum()) > 0     # the plane's weights learned
    _the_export_lists_and_the_library_steps(run / "control_itra.onnx", ["lane_centres"])
    with pytest.raises(SystemExit, match="add planes, not drop them"):
        main(["--quick", "--run-dir", str(run), "--steps", "10", "--eval-segments", "0", "--lane-centres", "0"])


def _the_export_lists_and_the_library_steps(onnx_path, extra_planes):
    """The export's raster lists the standard planes then `extra_planes`, and
    the library renders them and steps a car with the model on a SUMO net."""
    spec = json.loads(__import__("onnx").load(str(onnx_path)).metadata_props[0].value)
    assert spec["raster"]["channels"] == CONTRACT["standard_raster"]["channels"] + extra_planes
    from citra_eval import capi
    lib = capi.Citra()
    sc = capi.Scene(lib.load_model(onnx_path), lib.load_map(ROOT / "tests/fixtures/maps/tiny.net.xml"), seed=1)
    aid = sc.add_agent((4.5, 2.0, 1.4), (0.0, 0.0, 0.0, 3.0), 0)
    for _ in range(5):
        sc.step()
    assert np.isfinite(np.array([sc.report(aid).state.x, sc.report(aid).state.y])).all()


def test_planes_widen_a_run_after_its_planes_and_the_library_runs_the_export(tmp_path):
    """--yield-lines 1 on a checkpoint that sees the oncoming_lanes plane:
    conv1 is widened by a zero-weight plane after it (the model computes what
    it did), the export lists yield_lines last, the library renders it and
    steps a car with it; the plane cannot be dropped again; --lane-centres 1
    then adds its plane after both."""
    torch = pytest.importorskip("torch")
    from citra_train.train import main
    run = tmp_path / "run"
    main(["--quick", "--run-dir", str(run), "--steps", "4", "--eval-segments", "0", "--no-export", "--oncoming-lanes", "1"])
    s = main(["--quick", "--run-dir", str(run), "--steps", "6", "--eval-segments", "0", "--yield-lines", "1"])
    assert s["steps"] == 6 and s["onnx_max_abs_err"] < 1e-4
    ck = torch.load(run / "ckpt.pt", weights_only=False)
    assert ck["model_cfg"]["extra_channels"] == ["oncoming_lanes", "yield_lines"]
    assert ck["model"]["conv1.weight"].shape[1] == 11
    _the_export_lists_and_the_library_steps(run / "control_itra.onnx", ["oncoming_lanes", "yield_lines"])
    with pytest.raises(SystemExit, match="add planes, not drop them"):
        main(["--quick", "--run-dir", str(run), "--steps", "8", "--eval-segments", "0", "--yield-lines", "0"])
    # a plane that comes first in a fresh run's order (lane_centres) is added after the planes the run has
    main(["--quick", "--run-dir", str(run), "--steps", "8", "--eval-segments", "0", "--lane-centres", "1"])
    ck = torch.load(run / "ckpt.pt", weights_only=False)
    assert ck["model_cfg"]["extra_channels"] == ["oncoming_lanes", "yield_lines", "lane_centres"]
    assert ck["model"]["conv1.weight"].shape[1] == 12
    _the_export_lists_and_the_library_steps(run / "control_itra.onnx", ["oncoming_lanes", "yield_lines", "lane_centres"])
    # --yield-lines-init S starts the plane at light_red's weights times S (model and weight average alike)
    warm = tmp_path / "warm"
    main(["--quick", "--run-dir", str(warm), "--steps", "4", "--eval-segments", "0", "--no-export", "--ema-decay", "0.9"])
    main(["--quick", "--run-dir", str(warm), "--steps", "6", "--eval-segments", "0", "--no-export", "--yield-lines", "1",
          "--yield-lines-init", "0.5", "--pause-at", "4"])
    ck = torch.load(warm / "ckpt.pt", weights_only=False)
    red = CONTRACT["standard_raster"]["channels"].index("light_red")
    for weights in (ck["model"], ck["ema"]):
        w = weights["conv1.weight"]
        assert w.shape[1] == 10 and float(w[:, red].abs().sum()) > 0
        assert torch.equal(w[:, 9], w[:, red] * 0.5)


def test_a_run_on_the_oncoming_lanes_plane_resumed_on_the_net_one_swaps_it_in_place(tmp_path):
    """--oncoming-lanes 2 on a checkpoint trained with --oncoming-lanes 1:
    conv1 keeps its width and its weights for the plane, which is now
    oncoming_lanes_net (rendered by libcitra, listed in the export); going
    back is dropping a plane."""
    torch = pytest.importorskip("torch")
    from citra_train.train import main
    run = tmp_path / "run"
    main(["--quick", "--run-dir", str(run), "--steps", "4", "--eval-segments", "0", "--no-export", "--oncoming-lanes", "1"])
    before = torch.load(run / "ckpt.pt", weights_only=False)
    assert before["model_cfg"]["extra_channels"] == ["oncoming_lanes"]
    s = main(["--quick", "--run-dir", str(run), "--steps", "6", "--eval-segments", "0", "--oncoming-lanes", "2",
              "--oncoming-weight", "100"])
    assert s["steps"] == 6 and s["onnx_max_abs_err"] < 1e-4
    ck = torch.load(run / "ckpt.pt", weights_only=False)
    assert ck["model_cfg"]["extra_channels"] == ["oncoming_lanes_net"] and ck["model"]["conv1.weight"].shape[1] == 10
    spec = json.loads(__import__("onnx").load(str(run / "control_itra.onnx")).metadata_props[0].value)
    assert spec["raster"]["channels"] == CONTRACT["standard_raster"]["channels"] + ["oncoming_lanes_net"]
    with pytest.raises(SystemExit, match="add planes, not drop them"):
        main(["--quick", "--run-dir", str(run), "--steps", "8", "--eval-segments", "0", "--oncoming-lanes", "1"])


def test_sigterm_stops_training_after_the_step_under_way_and_keeps_it(tmp_path):
    """`kill PID` on a training run: it stops after the step under way and
    writes its checkpoint, history and log as at a pause, so a later run
    resumes from there (nothing since the last periodic checkpoint is lost)."""
    pytest.importorskip("torch")
    import signal
    import subprocess
    import time
    run = tmp_path / "run"
    cmd = [sys.executable, str(ROOT / "onnx" / "scripts" / "train.py"), "--quick", "--run-dir", str(run), "--steps",
           "100000", "--no-export", "--eval-segments", "0", "--log-every", "1", "--ckpt-minutes", "1000"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        t0 = time.time()
        while time.time() - t0 < 240 and not ((run / "train.log").exists() and "step      2/" in (run / "train.log").read_text()):
            assert p.poll() is None, p.stdout.read()
            time.sleep(0.2)
        p.send_signal(signal.SIGTERM)
        out, _ = p.communicate(timeout=120)
    finally:
        p.kill()
    assert p.returncode == 0, out
    log = (run / "train.log").read_text()
    assert "[signal] SIGTERM" in log and "[paused]" in log
    hist = json.loads((run / "history.json").read_text())
    assert 2 <= hist["step"] < 100000 and hist["phases"][-1]["end_step"] == hist["step"]
    import torch
    assert torch.load(run / "ckpt.pt", weights_only=False)["state"]["step"] == hist["step"]


def test_snapshots_keep_the_weights_every_n_steps_and_export_like_a_checkpoint(tmp_path):
    """--snapshot-every N: RUN/snapshots/step_K.pt at every multiple K of N,
    the weight average alone (no optimiser state), which export.py takes as
    it takes ckpt.pt: a later arm is gated against the run at its step."""
    torch = pytest.importorskip("torch")
    from citra_train.train import main
    run = tmp_path / "run"
    main(["--quick", "--run-dir", str(run), "--steps", "4", "--eval-segments", "0", "--no-export",
          "--ema-decay", "0.5", "--snapshot-every", "2"])
    snaps = sorted(p.name for p in (run / "snapshots").iterdir())
    assert snaps == ["step_2.pt", "step_4.pt"]
    snap = torch.load(run / "snapshots" / "step_4.pt", weights_only=False)
    assert "opt" not in snap and snap["state"]["step"] == 4
    ck = torch.load(run / "ckpt.pt", weights_only=False)
    assert all(torch.equal(snap["ema"][k], ck["ema"][k]) for k in ck["ema"])   # the run ended at step 4
    assert (run / "snapshots" / "step_4.pt").stat().st_size < 0.6 * (run / "ckpt.pt").stat().st_size
    sys.path.insert(0, str(ROOT / "onnx" / "scripts"))
    from export import export_variant
    info = export_variant("control-itra", run / "snapshots" / "step_2.pt", tmp_path / "s2.onnx", weights="ema")
    assert info["max_abs_err_torch_vs_ort"] < 1e-4
