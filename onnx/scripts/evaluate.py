#!/usr/bin/env python3
"""Evaluation of the exported ONNX models through libcitra (the paper's Tables 1-5).

Every number comes from target/release/libcitra.so (ctypes binding
onnx/citra_eval/capi.py) running onnx/models/*.onnx; torch is never imported.

    onnx/.venv-eval/bin/python onnx/scripts/evaluate.py indist      # Tables 1-2  -> onnx/eval/table1_indist_4s.md, table2_indist_8s.md
    onnx/.venv-eval/bin/python onnx/scripts/evaluate.py ood         # Tables 3-4  -> onnx/eval/table3_ood_single.md, table4_ood_multi.md
    onnx/.venv-eval/bin/python onnx/scripts/evaluate.py speeds      # Table 5     -> onnx/eval/table5_ood_target_speed.md
    onnx/.venv-eval/bin/python onnx/scripts/evaluate.py figures     # onnx/eval/*.png, *.gif
    onnx/.venv-eval/bin/python onnx/scripts/evaluate.py tables      # rewrite the tables from onnx/eval/raw/*.json
    onnx/.venv-eval/bin/python onnx/scripts/evaluate.py all         # everything above
    onnx/.venv-eval/bin/python onnx/scripts/evaluate.py gate --model onnx/models/default.onnx
                # the driving-quality gate (issue 10): -> onnx/eval/gate/<model stem>/gate.json, gate.md;
                # --quick for a smoke run, --jobs N worker processes (default 2), --parts indist,ood,towns,tde,sumo

Development against the fixture: `--model onnx/models/fixture.onnx --out /tmp/evaldev`
(uses that file for every model name).
"""
from __future__ import annotations

import argparse
import sys
import os
import time
from pathlib import Path

ONNX = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ONNX))

from citra_eval import run  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=["indist", "ood", "speeds", "figures", "tables", "all", "gate", "compare"])
    ap.add_argument("reports", nargs="*", type=Path, help="compare: gate.json files (the first is the reference)")
    ap.add_argument("--out", type=Path, default=None,
                    help=f"output folder (default {run.DEFAULT_OUT}; gate: onnx/eval/gate/<model file stem>)")
    ap.add_argument("--model", default=None, help="use this ONNX file for every model name (development)")
    ap.add_argument("--models", default="itra,control_itra_last_timestep,control_itra",
                    help="in-distribution models (names of onnx/models/<name>.onnx)")
    ap.add_argument("--segments", type=int, default=200, help="validation segments (random subset, seeded)")
    ap.add_argument("--samples", type=int, default=6, help="samples per validation segment")
    ap.add_argument("--inits", type=int, default=20, help="OOD initialisations per case (Tables 3-4)")
    ap.add_argument("--ood-samples", type=int, default=4, help="OOD samples per initialisation (Tables 3-4)")
    ap.add_argument("--modes", default="single,multi")
    ap.add_argument("--speed-inits", type=int, default=10, help="initialisations per case for Table 5's conditioned rows")
    ap.add_argument("--speed-samples", type=int, default=2, help="samples per initialisation for Table 5's conditioned rows")
    ap.add_argument("--multi-inits", type=int, default=None, help="initialisations per case in multi-agent mode (default: --inits)")
    ap.add_argument("--traffic-radius", type=float, default=50.0)
    ap.add_argument("--ood-maps", default="net", help="ood/speeds: net (our SUMO nets of the CARLA towns), "
                    "lanelet2 (torchdrivesim's maps, TorchDriveEnv's initialisation), or both: net,lanelet2")
    ap.add_argument("--jobs", type=int, default=None, help="worker processes (default 1; gate: 2)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--latent-scale", type=float, default=None,
                    help="scale of the models' latent noise in every scene (Scene.latent_scale; default 1, the prior)")
    ap.add_argument("--quick", action="store_true", help="gate: smoke sizes (a few episodes of every part)")
    ap.add_argument("--parts", default="indist,ood,towns,tde,sumo", help="gate: the parts to run (ood: the held-out split, reported only)")
    ap.add_argument("--update", action="store_true",
                    help="gate: --out already holds this model's report; run --parts again and keep the other parts from it")
    ap.add_argument("--data", type=Path, default=None, help="gate: dataset root (default $CITRA_DATA or onnx/datasets/v2)")
    ap.add_argument("--ego-policy", default=None,
                    help="gate --parts tde: ppo:PATH or sac:PATH, a stable-baselines3 policy (python/examples/train_ppo.py) "
                         "drives the ego instead of the model; the model drives the traffic")
    a = ap.parse_args(argv)
    if a.latent_scale is not None:
        # Environment, so that worker processes (--jobs) see it too (citra_eval.capi.latent_scale).
        os.environ["CITRA_EVAL_LATENT_SCALE"] = repr(float(a.latent_scale))
    t0 = time.time()
    if a.what == "compare":
        from citra_eval import gate
        if len(a.reports) < 2:
            ap.error("compare needs two or more gate.json files")
        print(gate.compare_markdown(a.reports))
        return 0
    if a.what == "gate":
        if not a.model:
            ap.error("gate needs --model FILE")
        from citra_eval import gate
        rep = gate.run_gate(a.model, a.out, quick=a.quick, procs=a.jobs or 2, data_root=a.data,
                            parts=[p for p in a.parts.split(",") if p], ego_policy=a.ego_policy,
                            update=a.update)
        print("\n".join(gate.gate_lines(rep)))
        print(f"wall {rep['timing']['wall_s']:.0f} s, CPU {rep['timing']['cpu_s']:.0f} s; "
              f"wrote {a.out or gate.default_out(a.model)}/gate.json, gate.md")
        return 0 if rep["pass"] else 1
    a.jobs = a.jobs or 1
    a.out = a.out or run.DEFAULT_OUT
    a.out.mkdir(parents=True, exist_ok=True)
    modes = [m for m in a.modes.split(",") if m]
    if a.what in ("indist", "all"):
        run.run_indist([m for m in a.models.split(",") if m], a.out, a.segments, a.samples, a.jobs, a.seed, a.model)
    ood_maps = [m for m in a.ood_maps.split(",") if m]
    if a.what in ("ood", "all"):
        for maps in ood_maps:
            for mode in modes:
                n = a.multi_inits if (mode == "multi" and a.multi_inits) else a.inits
                run.run_ood("waypoints", [mode], a.out, n, a.ood_samples, a.jobs, a.seed, a.model, a.traffic_radius, maps=maps)
    if a.what in ("speeds", "all"):
        for mode in modes:     # Table 5 stays on the nets (its "No" rows are the waypoint run's)
            run.run_ood("speeds", [mode], a.out, a.speed_inits, a.speed_samples, a.jobs, a.seed, a.model, a.traffic_radius)
    if a.what in ("figures", "all"):
        from citra_eval import figures
        figures.make_all(a.out, override=a.model)
    if a.what == "tables":
        run.write_indist_tables(a.out)
        run.write_ood_tables(a.out)
    run.log(f"{a.what} done in {time.time() - t0:.0f} s")


if __name__ == "__main__":
    sys.exit(main())
