"""Environment steps per second of citra.gym (TorchDriveEnv's waypoint suites
on the library), for 1 and 16 environments in one gymnasium SyncVectorEnv,
with the wall time and the CPU time of this thread beside it.

    python python/examples/bench_gym.py                      # 1 and 16 envs, traffic by the default model
    python python/examples/bench_gym.py --envs 1 --steps 50 --ego-only

One vector step steps every environment once (an environment step = one
0.1 s step of its scene: the ego's action, ~95 traffic agents' birdviews and
model call, kinematics, checks and the ego's observation). Episodes restart
by gymnasium's autoreset, so resets are part of the cost. The policy is a
fixed gentle throttle (the action does not change the cost).
"""
from __future__ import annotations

import argparse
import json
import platform
import subprocess
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import citra
import citra.gym as cg


def commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=Path(__file__).parent, capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def bench(n: int, steps: int, split: str, ego_only: bool, seed: int) -> dict:
    envs = gym.vector.SyncVectorEnv([lambda: cg.WaypointSuiteEnv(split, ego_only=ego_only) for _ in range(n)])
    t0, c0 = time.perf_counter(), time.thread_time()
    envs.reset(seed=seed)
    reset_wall, reset_cpu = time.perf_counter() - t0, time.thread_time() - c0
    action = np.tile(np.array([0.5, 0.0], np.float32), (n, 1))
    agents, episodes = [], 0
    parts = np.zeros(4)         # the library's step: render, model, kinematics and checks, total (thread CPU s)
    t0, c0 = time.perf_counter(), time.thread_time()
    for _ in range(steps):
        _, _, term, trunc, _ = envs.step(action)
        episodes += int(np.sum(term | trunc))
        for e in envs.envs:
            p = e._scene.last_step_profile()
            parts += (p.render_cpu, p.model_cpu, p.kinematics_and_checks_cpu, p.total_cpu)
        agents.append(sum(e._scene.agent_count for e in envs.envs))
    wall, cpu = time.perf_counter() - t0, time.thread_time() - c0
    # the profile calls are ~10 us each: not taken out of wall and cpu
    envs.close()
    return {"envs": n, "vector_steps": steps, "env_steps": n * steps, "episodes_ended": episodes,
            "mean_agents_per_env": float(np.mean(agents)) / n, "wall_s": wall, "thread_cpu_s": cpu,
            "env_steps_per_s_wall": n * steps / wall, "env_steps_per_s_cpu": n * steps / cpu,
            "ms_per_env_step_wall": 1e3 * wall / (n * steps), "ms_per_env_step_cpu": 1e3 * cpu / (n * steps),
            "first_reset_wall_s": reset_wall, "first_reset_cpu_s": reset_cpu,
            "library_step_cpu_ms": {k: 1e3 * v / (n * steps) for k, v in
                                    zip(["render", "model", "kinematics_and_checks", "total"], parts)}}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--envs", type=int, nargs="+", default=[1, 16])
    ap.add_argument("--steps", type=int, default=200, help="vector steps per configuration (200 = one episode)")
    ap.add_argument("--split", default="training", choices=["training", "validation"])
    ap.add_argument("--ego-only", action="store_true", help="no traffic (TorchDriveEnv's ego_only)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", help="also write the results here")
    a = ap.parse_args()
    model = cg.default_model()
    meta = {"model": model.variant, "library": citra.version(), "commit": commit(), "split": a.split,
            "ego_only": a.ego_only, "cpu": platform.processor() or platform.machine(), "python": platform.python_version()}
    print(" ".join(f"{k}={v}" for k, v in meta.items()))
    rows = []
    for n in a.envs:
        r = bench(n, a.steps, a.split, a.ego_only, a.seed)
        rows.append(r)
        print(f"{n:3d} envs: {r['env_steps_per_s_wall']:8.1f} env steps/s wall ({r['ms_per_env_step_wall']:.2f} ms each), "
              f"{r['env_steps_per_s_cpu']:8.1f} per thread-CPU s ({r['ms_per_env_step_cpu']:.2f} ms each), "
              f"{r['mean_agents_per_env']:.0f} agents per env, {r['episodes_ended']} episodes ended", flush=True)
        lib = r["library_step_cpu_ms"]
        print(f"          the library's step per env step (thread CPU): render {lib['render']:.2f} ms, model "
              f"{lib['model']:.2f} ms, kinematics and checks {lib['kinematics_and_checks']:.2f} ms, total "
              f"{lib['total']:.2f} ms; the rest (Python env, observation, resets) "
              f"{r['ms_per_env_step_cpu'] - lib['total']:.2f} ms", flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps({"meta": meta, "results": rows}, indent=1))
        print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
