"""Environment steps per second of citra.gym (TorchDriveEnv's waypoint suites
on the library), for 1 and 16 environments in a gymnasium SyncVectorEnv (one
thread), citra.gym.BatchedVectorEnv (every scene stepped in one library call
on up to --threads threads) or AsyncVectorEnv (one worker process per
environment), with the wall time, the process CPU time (all threads; for
AsyncVectorEnv the workers' too) and the main thread's CPU time beside it; and, beside
them, TorchDriveEnv's own cost per step without its service: torchdrivesim's
CPU renderer and infraction checks on a TorchDriveEnv-built simulator.

    python python/examples/bench_gym.py                               # 1 and 16 envs, SyncVectorEnv, default model traffic
    python python/examples/bench_gym.py --vector sync async --torchdrivesim --tds-python /tmp/tds/bin/python
    python python/examples/bench_gym.py --envs 16 --vector sync batched --threads 0 --repeat 3
    python python/examples/bench_gym.py --envs 1 --steps 50 --ego-only

One vector step steps every environment once (an environment step = one
0.1 s step of its scene: the ego's action, ~95 traffic agents' birdviews and
model call, kinematics, checks and the ego's observation). Episodes restart
by gymnasium's autoreset, so resets are part of the cost. The policy is a
fixed gentle throttle (the action does not change the cost).

TorchDriveEnv (--torchdrivesim): needs `torchdrivesim==0.2.3` (pip; it pulls
torch, opencv-python, shapely, invertedai) in this interpreter or in the one
given by --tds-python. The simulator is built as TorchDriveEnv's
build_simulator builds it (TorchDriveConfig with the left-handed CV2
renderer, nograd collisions, the town's road mesh, traffic controls and
light controller, the case's waypoint goals, HomogeneousWrapper, the ego
the only non-NPC) on carla_Town03 (validation case 2) with background
snapshot agents of that town up to 95 in place of the service's
initialisation, the NPCs standing still (their driving is the service's,
not reachable here: earlier measured at about 0.40 s per call). Timed per
step: the step (kinematics, lights ticked 0.1 s), the observation
(`render_egocentric`, the 64 x 64 RGB birdview), and the three infraction
checks, which TorchDriveEnv's step calls twice (is_terminated and get_info).
Without pytorch3d (not installable here) torchdrivesim's off-road check is
its pure-PyTorch fallback.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=Path(__file__).parent, capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _proc_cpu(pid: int) -> float:
    """utime + stime of a process (s), from /proc (0 where unreadable)."""
    try:
        f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return 0.0


def bench(n: int, steps: int, split: str, ego_only: bool, seed: int, vector: str = "sync", threads: int = 0,
          traffic: str = "model") -> dict:
    import gymnasium as gym
    import citra.gym as cg

    fns = [lambda: cg.WaypointSuiteEnv(split, ego_only=ego_only, traffic=traffic) for _ in range(n)]
    workers = []
    if vector == "sync":
        envs = gym.vector.SyncVectorEnv(fns)
    elif vector == "batched":
        envs = cg.BatchedVectorEnv(fns, threads=threads)
    else:
        envs = gym.vector.AsyncVectorEnv(fns, context="spawn")
        workers = [p.pid for p in envs.processes]

    def cpu_all():
        return time.process_time() + sum(_proc_cpu(p) for p in workers)

    t0, c0, p0 = time.perf_counter(), time.thread_time(), cpu_all()
    envs.reset(seed=seed)
    reset_wall, reset_cpu = time.perf_counter() - t0, cpu_all() - p0
    action = np.tile(np.array([0.5, 0.0], np.float32), (n, 1))
    agents, episodes = [], 0
    parts = np.zeros(4)         # the library's step: render, model, kinematics and checks, total (thread CPU s)
    t0, c0, p0 = time.perf_counter(), time.thread_time(), cpu_all()
    for _ in range(steps):
        _, _, term, trunc, info = envs.step(action)
        episodes += int(np.sum(term | trunc))
        if vector != "async":
            for e in envs.envs:
                p = e._scene.last_step_profile()
                parts += (p.render_cpu, p.model_cpu, p.kinematics_and_checks_cpu, p.total_cpu)
            agents.append(sum(e._scene.agent_count for e in envs.envs))
    wall, cpu, pcpu = time.perf_counter() - t0, time.thread_time() - c0, cpu_all() - p0
    # the profile calls are ~10 us each: not taken out of wall and cpu
    envs.close()
    m = n * steps
    row = {"traffic": "none" if ego_only else traffic, "vector": vector, "threads": threads if vector == "batched" else 1, "envs": n, "vector_steps": steps, "env_steps": m, "episodes_ended": episodes,
           "wall_s": wall, "process_cpu_s": pcpu, "thread_cpu_s": cpu,
           "env_steps_per_s_wall": m / wall, "env_steps_per_s_process_cpu": m / pcpu,
           "ms_per_env_step_wall": 1e3 * wall / m, "ms_per_env_step_process_cpu": 1e3 * pcpu / m,
           "first_reset_wall_s": reset_wall, "first_reset_process_cpu_s": reset_cpu}
    if vector != "async":
        row.update({"mean_agents_per_env": float(np.mean(agents)) / n,
                    "env_steps_per_s_cpu": m / cpu, "ms_per_env_step_cpu": 1e3 * cpu / m,
                    "library_step_cpu_ms": {k: 1e3 * v / m for k, v in
                                            zip(["render", "model", "kinematics_and_checks", "total"], parts)}})
    return row


# --- TorchDriveEnv's cost per step (torchdrivesim 0.2.3) --------------------------------

def bench_torchdrivesim(steps: int = 30, agents: int = 95, case: int = 2) -> dict:
    """See the module docs. Thread CPU and wall ms per call, medians over `steps`."""
    import torch
    from torchdrivesim.goals import WaypointGoal
    from torchdrivesim.kinematic import KinematicBicycle
    from torchdrivesim.map import find_map_config, traffic_controls_from_map_config
    from torchdrivesim.rendering import renderer_from_config
    from torchdrivesim.rendering.base import RendererConfig
    from torchdrivesim.simulator import CollisionMetric, HomogeneousWrapper, NPCWrapper, Simulator, TorchDriveConfig
    from torchdrivesim.traffic_lights import current_light_state_tensor_from_controller
    import torchdrivesim
    import citra.torchdrive as tdv

    torch.set_num_threads(1)
    cases = {c.index: c for c in tdv.load_cases("validation")}
    c = cases[case]
    town = tdv.check_town(c.town)            # an allowed town only
    wps = np.asarray(c.waypoints, dtype=np.float64)
    p0, p1 = wps[0], wps[1]
    ego = [*(0.5 * (p0 + p1)), float(np.arctan2(p1[1] - p0[1], p1[0] - p0[0])), 5.0]   # CARLA frame
    states, attrs = [ego], [[5.0, 2.0, 0.9]]
    for snap in tdv.background_snapshots(town):
        for s, a in zip(snap["agent_states"], snap["agent_attributes"]):
            xy = np.array([s["center"]["x"], s["center"]["y"]])
            if len(states) < agents and min(np.hypot(*(xy - np.array(q[:2]))) for q in states) > 6.0:
                states.append([xy[0], xy[1], s["orientation"], s["speed"]])
                attrs.append([a["length"], a["width"], a["rear_axis_offset"]])
    cfg = TorchDriveConfig(renderer=RendererConfig(left_handed_coordinates=True, highlight_ego_vehicle=True),
                           collision_metric=CollisionMetric.nograd, left_handed_coordinates=True)
    T = {"step": [], "observation": [], "offroad": [], "collision": [], "traffic_light": []}
    W = {k: [] for k in T}
    with torch.no_grad():
        t0 = time.perf_counter()
        map_cfg = find_map_config(f"carla_{town}")
        ctl = map_cfg.traffic_light_controller
        light_ids = [s.actor_id for s in map_cfg.stoplines if s.agent_type == "traffic_light"]
        tc = traffic_controls_from_map_config(map_cfg)
        tc["traffic_light"].set_state(current_light_state_tensor_from_controller(ctl, light_ids).unsqueeze(0))
        mesh = map_cfg.road_mesh
        st = torch.tensor(states, dtype=torch.float32).unsqueeze(0)
        at = torch.tensor(attrs, dtype=torch.float32).unsqueeze(0)
        km = KinematicBicycle()
        km.set_params(lr=at[..., 2])
        km.set_state(st)
        renderer = renderer_from_config(cfg.renderer, static_mesh=mesh)
        a = st.shape[1]
        goals = WaypointGoal(
            dict(vehicle=torch.Tensor(wps).unsqueeze(-2).unsqueeze(0).unsqueeze(0).expand(-1, a, -1, -1, -1)),
            dict(vehicle=torch.tensor([False] + [True] * (len(wps) - 1)).unsqueeze(-1).unsqueeze(0).unsqueeze(0)
                 .expand(-1, a, -1, -1)))
        sim = Simulator(cfg=cfg, road_mesh=mesh, kinematic_model=dict(vehicle=km),
                        agent_size=dict(vehicle=at[..., :2]),
                        initial_present_mask=dict(vehicle=torch.ones_like(st[..., 0], dtype=torch.bool)),
                        renderer=renderer, traffic_controls=tc, waypoint_goals=goals)
        npc = torch.ones(a, dtype=torch.bool)
        npc[0] = False
        sim = NPCWrapper(HomogeneousWrapper(sim), npc_mask=npc)
        build = time.perf_counter() - t0
        obs = None
        for _ in range(steps):
            for k, f in [("step", lambda: (ctl.tick(0.1), sim.get_innermost_simulator().traffic_controls[
                             "traffic_light"].set_state(current_light_state_tensor_from_controller(ctl, light_ids)
                                                        .unsqueeze(0)), sim.step(torch.tensor([[[0.2, 0.0]]])))),
                         ("observation", lambda: sim.render_egocentric().cpu().numpy().astype(np.uint8)),
                         ("offroad", sim.compute_offroad), ("collision", sim.compute_collision),
                         ("traffic_light", sim.compute_traffic_lights_violations)]:
                c0, w0 = time.thread_time(), time.perf_counter()
                out = f()
                T[k].append(time.thread_time() - c0)
                W[k].append(time.perf_counter() - w0)
                if k == "observation":
                    obs = out
    cpu = {k: 1e3 * float(np.median(v)) for k, v in T.items()}
    wall = {k: 1e3 * float(np.median(v)) for k, v in W.items()}
    checks = ("offroad", "collision", "traffic_light")
    per_step = lambda d: d["step"] + d["observation"] + 2 * sum(d[k] for k in checks)
    return {"torchdrivesim": torchdrivesim.__version__ if hasattr(torchdrivesim, "__version__") else "0.2.3",
            "town": f"carla_{town}", "agents": a, "renderer": type(renderer).__name__,
            "observation_shape": list(obs.shape), "build_s": build, "steps": steps,
            "cpu_ms": cpu, "wall_ms": wall, "observation_cpu_ms_min_max": [1e3 * min(T["observation"]),
                                                                          1e3 * max(T["observation"])],
            "per_step_cpu_ms_without_service": per_step(cpu), "per_step_wall_ms_without_service": per_step(wall),
            "service_s_per_step_earlier": 0.40}


def torchdrivesim_row(a) -> dict | None:
    try:
        import torchdrivesim  # noqa: F401
        return bench_torchdrivesim(a.tds_steps)
    except ImportError:
        if not a.tds_python:
            print("torchdrivesim is not importable here and --tds-python is not given: TorchDriveEnv's row skipped")
            return None
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "tds.json"
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(__file__).resolve().parents[1])] +
                                                          [p for p in [os.environ.get("PYTHONPATH")] if p]))
        subprocess.run([a.tds_python, __file__, "--torchdrivesim-only", "--tds-steps", str(a.tds_steps),
                        "--json", str(out)], check=True, env=env)
        return json.loads(out.read_text())


def table(rows, tds) -> str:
    lines = ["| environments | vector env | traffic | agents per scene | env steps/s (wall) | env steps/s (process CPU) | "
             "CPU ms per env step | of which the library's step (render / model / rest), thread CPU |",
             "|---:|---|---|---:|---:|---:|---:|---|"]
    for r in rows:
        lib = r.get("library_step_cpu_ms")
        part = (f"{lib['total']:.1f} ({lib['render']:.1f} / {lib['model']:.1f} / {lib['kinematics_and_checks']:.2f})"
                if lib else "")
        ag = f"{r['mean_agents_per_env']:.0f}" if "mean_agents_per_env" in r else ""
        vec = f"batched ({r['threads']} threads)" if r["vector"] == "batched" else r["vector"]
        lines.append(f"| {r['envs']} | {vec} | {r.get('traffic', '')} | {ag} | {r['env_steps_per_s_wall']:,.0f} | "
                     f"{r['env_steps_per_s_process_cpu']:,.0f} | {r['ms_per_env_step_process_cpu']:.2f} | {part} |")
    if tds:
        c, w = tds["cpu_ms"], tds["wall_ms"]
        lines += ["", f"TorchDriveEnv 0.1.1's step without its service (torchdrivesim, {tds['renderer']}, "
                      f"{tds['town']}, {tds['agents']} agents), ms per call, thread CPU (wall):", "",
                  "| step (kinematics, lights) | observation (render_egocentric 64x64) | off-road check | collision check "
                  "| red-light check | per env step (checks twice) | service call (earlier) |",
                  "|---:|---:|---:|---:|---:|---:|---:|",
                  f"| {c['step']:.1f} ({w['step']:.1f}) | {c['observation']:.1f} ({w['observation']:.1f}) | "
                  f"{c['offroad']:.1f} ({w['offroad']:.1f}) | {c['collision']:.1f} ({w['collision']:.1f}) | "
                  f"{c['traffic_light']:.1f} ({w['traffic_light']:.1f}) | {tds['per_step_cpu_ms_without_service']:.0f} "
                  f"({tds['per_step_wall_ms_without_service']:.0f}) | ~{1e3 * tds['service_s_per_step_earlier']:.0f} |"]
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--envs", type=int, nargs="+", default=[1, 16])
    ap.add_argument("--vector", nargs="+", default=["sync"], choices=["sync", "batched", "async"])
    ap.add_argument("--threads", type=int, default=0, help="BatchedVectorEnv's threads (0: one per core)")
    ap.add_argument("--repeat", type=int, default=1, help="run each configuration this many times (interleaved)")
    ap.add_argument("--steps", type=int, default=200, help="vector steps per configuration (200 = one episode)")
    ap.add_argument("--split", default="training", choices=["training", "validation"])
    ap.add_argument("--ego-only", action="store_true", help="no traffic (TorchDriveEnv's ego_only)")
    ap.add_argument("--traffic", nargs="+", default=["model"], choices=["model", "rules"],
                    help="who drives the traffic (citra.gym's traffic=): the model, citra.traffic's rules, or both")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--torchdrivesim", action="store_true", help="also time TorchDriveEnv's step (see the docs)")
    ap.add_argument("--tds-python", help="an interpreter with torchdrivesim==0.2.3 (when this one has none)")
    ap.add_argument("--tds-steps", type=int, default=30)
    ap.add_argument("--torchdrivesim-only", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--json", help="also write the results here")
    a = ap.parse_args()
    if a.torchdrivesim_only:
        r = bench_torchdrivesim(a.tds_steps)
        Path(a.json).write_text(json.dumps(r, indent=1))
        return
    import citra
    import citra.gym as cg
    model = cg.default_model()
    meta = {"model": model.variant, "library": citra.version(), "commit": commit(), "split": a.split,
            "ego_only": a.ego_only, "cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
            "load": os.getloadavg()[0], "python": platform.python_version()}
    print(" ".join(f"{k}={v}" for k, v in meta.items()))
    rows = []
    # Configurations interleaved round by round, so that a change in the
    # machine's load falls on all of them alike.
    for rep in range(a.repeat):
        for n in a.envs:
            for vector, traffic in [(v, t) for v in a.vector for t in a.traffic]:
                r = bench(n, a.steps, a.split, a.ego_only, a.seed, vector, a.threads, traffic)
                r["round"] = rep
                rows.append(r)
                label = (f"{vector}, {a.threads} threads" if vector == "batched" else vector) + f", traffic {r['traffic']}"
                print(f"{n:3d} envs ({label}): {r['env_steps_per_s_wall']:8.1f} env steps/s wall "
                      f"({r['ms_per_env_step_wall']:.2f} ms each), {r['env_steps_per_s_process_cpu']:8.1f} per "
                      f"process-CPU s ({r['ms_per_env_step_process_cpu']:.2f} ms each), {r['episodes_ended']} "
                      "episodes ended", flush=True)
                lib = r.get("library_step_cpu_ms")
                if lib:
                    # batched: the library's steps ran on several threads, so the rest is the process's CPU less them
                    cpu = r["ms_per_env_step_process_cpu" if vector == "batched" else "ms_per_env_step_cpu"]
                    print(f"          {r['mean_agents_per_env']:.0f} agents per env; the library's step per env step "
                          f"(thread CPU): render {lib['render']:.2f} ms, model {lib['model']:.2f} ms, kinematics and "
                          f"checks {lib['kinematics_and_checks']:.2f} ms, total {lib['total']:.2f} ms; the rest (Python "
                          f"env, observation, resets) {cpu - lib['total']:.2f} ms", flush=True)
    tds = torchdrivesim_row(a) if a.torchdrivesim else None
    meta["load_after"] = os.getloadavg()[0]
    print()
    print(table(rows, tds))
    if a.json:
        Path(a.json).write_text(json.dumps({"meta": meta, "results": rows, "torchdrivesim": tds}, indent=1))
        print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
