"""PPO (stable-baselines3, CPU) on citra/WaypointSuite-v0 for a fixed CPU
budget, then an evaluation on TorchDriveEnv's five validation cases beside
Control-ITRA driving the ego itself (the paper's Tables 3-4 columns:
collision, off-road and red-light rates, waypoints reached, episode length,
return).

    pip install -e "./python[rl]"     # stable-baselines3 (torch), gymnasium, PyYAML
    nice -n 10 python python/examples/train_ppo.py --cpu-minutes 25 --out runs/ppo
    python python/examples/train_ppo.py --eval-only --out runs/ppo          # evaluate a saved policy again

Training: the "training" split (TorchDriveEnv's training_cases.yml in the
allowed towns), Control-ITRA traffic (the embedded default model; --ego-only:
none), TorchDriveEnv's reward and termination, `--envs` environments in one
DummyVecEnv (one thread; torch on one thread too), actions rescaled to
[-1, 1]. The policy: a small CNN on the birdview planes (9 x 64 x 64) with
the speed beside it, PPO's defaults otherwise (n_steps per env, batch 64,
n_epochs, learning rate 3e-4, gamma 0.99). It stops when this process has
used --cpu-minutes of CPU time (all threads, time.process_time()), so the
budget means the same on a busy machine; the wall time is logged beside it.

Evaluation: --eval-episodes episodes per validation case (seeds 1000, 1001,
...; the same seeds for every driver: the same starts, traffic and light
phases), the deterministic policy, each until its first infraction or 200
steps; "control-itra" is WaypointSuiteEnv(ego_model=True): the model drives
the ego toward its current waypoint. Returns with both distance cutoffs
(TorchDriveEnv's 0.5 m, the paper's 0.25 m).

The repository's out-of-domain harness (the gate's TorchDriveEnv part) takes
the saved policy as the ego beside the model's own row (docs/gym.md):

    build/pyenv/bin/python onnx/scripts/evaluate.py gate --model onnx/models/default.onnx --parts tde \
        --ego-policy ppo:runs/ppo/ppo_waypoint_suite.zip --out runs/ppo/harness
"""
from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from torch import nn

import citra.gym as cg
import citra.torchdrive as tdv

UNIT_LOW, UNIT_HIGH = np.full(2, -1.0, np.float32), np.full(2, 1.0, np.float32)


def make_env(split: str, ego_only: bool, model: str | None, **kw):
    def thunk():
        env = cg.WaypointSuiteEnv(split, ego_only=ego_only, model=model, **kw)
        return gym.wrappers.RescaleAction(env, UNIT_LOW, UNIT_HIGH)   # seeded by the vector env (PPO's seed + index)
    return thunk


def extractor_class():
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    class BirdviewCNN(BaseFeaturesExtractor):
        """Birdview [C, 64, 64] -> a small CNN -> 256 features, with speed / 10 beside them."""

        def __init__(self, observation_space, features_dim: int = 256):
            super().__init__(observation_space, features_dim)
            c, h, w = observation_space["birdview"].shape
            self.cnn = nn.Sequential(
                nn.Conv2d(c, 16, 5, stride=2, padding=2), nn.ReLU(),
                nn.Conv2d(16, 32, 3, stride=2, padding=1), nn.ReLU(),
                nn.Conv2d(32, 32, 3, stride=2, padding=1), nn.ReLU(),
                nn.Flatten())
            with torch.no_grad():
                n = self.cnn(torch.zeros(1, c, h, w)).shape[1]
            self.head = nn.Sequential(nn.Linear(n + 1, features_dim), nn.ReLU())

        def forward(self, obs):
            return self.head(torch.cat([self.cnn(obs["birdview"]), obs["speed"] / 10.0], dim=1))

    return BirdviewCNN


def train(a, out: Path) -> dict:
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    venv = VecMonitor(DummyVecEnv([make_env("training", a.ego_only, a.model) for _ in range(a.envs)]))
    model = PPO("MultiInputPolicy", venv, n_steps=a.n_steps, batch_size=64, n_epochs=a.n_epochs, learning_rate=3e-4,
                gamma=0.99, seed=a.seed, device="cpu", verbose=0,
                policy_kwargs=dict(features_extractor_class=extractor_class(), net_arch=dict(pi=[64], vf=[64])))
    budget = 60.0 * a.cpu_minutes
    log = []

    class Budget(BaseCallback):
        def __init__(self):
            super().__init__()
            self.c0, self.t0 = time.process_time(), time.perf_counter()

        def _on_step(self) -> bool:
            return (time.process_time() - self.c0 < budget and self.num_timesteps < a.max_timesteps
                    and time.perf_counter() - self.t0 < 60.0 * a.max_wall_minutes)

        def _on_rollout_end(self) -> None:
            ep = [e["r"] for e in self.model.ep_info_buffer]
            ln = [e["l"] for e in self.model.ep_info_buffer]
            row = {"timesteps": self.num_timesteps, "cpu_s": time.process_time() - self.c0,
                   "wall_s": time.perf_counter() - self.t0,
                   "ep_return_mean": float(np.mean(ep)) if ep else None,
                   "ep_length_mean": float(np.mean(ln)) if ln else None}
            log.append(row)
            print(json.dumps(row), flush=True)

    cb = Budget()
    model.learn(total_timesteps=10 ** 9, callback=cb)
    cpu, wall = time.process_time() - cb.c0, time.perf_counter() - cb.t0
    model.save(out / "ppo_waypoint_suite.zip")
    venv.close()
    res = {"timesteps": int(model.num_timesteps), "cpu_s": cpu, "wall_s": wall, "envs": a.envs,
           "cpu_minutes_budget": a.cpu_minutes, "max_wall_minutes": a.max_wall_minutes,
           "n_steps": a.n_steps, "n_epochs": a.n_epochs, "ego_only": a.ego_only, "log": log}
    (out / "train.json").write_text(json.dumps(res, indent=1))
    print(f"trained {model.num_timesteps} env steps in {cpu:.0f} s CPU, {wall:.0f} s wall -> "
          f"{out / 'ppo_waypoint_suite.zip'}", flush=True)
    return res


def evaluate(driver: str, policy, a) -> dict:
    """driver "ppo" (policy: a stable-baselines3 model) or "control-itra"."""
    env = cg.WaypointSuiteEnv("validation", model=a.model, ego_model=(driver == "control-itra"))
    wrapped = gym.wrappers.RescaleAction(env, UNIT_LOW, UNIT_HIGH)
    cases = [c.index for c in env.cases] if a.eval_cases is None else a.eval_cases
    episodes = []
    c0, t0 = time.process_time(), time.perf_counter()
    for case in cases:
        for k in range(a.eval_episodes):
            obs, info = wrapped.reset(seed=1000 + k, options={"case": case})
            paper = tdv.TDEReward(env.waypoints, distance_cutoff=0.25)   # the paper's return beside the env's
            prev, ret, steps, term = env.ego_state.copy(), 0.0, 0, ""
            while True:
                if policy is None:
                    act = np.zeros(2, np.float32)
                else:
                    act, _ = policy.predict(obs, deterministic=True)
                obs, r, terminated, truncated, info = wrapped.step(act)
                paper.step(prev, env.ego_state)
                prev = env.ego_state.copy()
                ret += r
                steps += 1
                if terminated or truncated:
                    term = info["termination"]
                    break
            episodes.append({"case": case, "seed": 1000 + k, "steps": steps, "termination": term,
                             "waypoints_reached": info["reached_waypoint_num"], "return_cutoff_0.5": ret,
                             "return_cutoff_0.25": paper.total})
    env.close()
    n = len(episodes)

    def rate(key, val=None):
        v = np.array([float(e["termination"] == val) if val else float(e[key]) for e in episodes])
        return float(v.mean()), float(v.std(ddof=1) / math.sqrt(n)) if n > 1 else 0.0

    row = {"driver": driver, "episodes": n}
    for name, key, val in [("collision", None, "collision"), ("offroad", None, "offroad"),
                           ("red_light", None, "traffic_light_violation"), ("waypoints", "waypoints_reached", None),
                           ("length", "steps", None), ("return_0.25", "return_cutoff_0.25", None),
                           ("return_0.5", "return_cutoff_0.5", None)]:
        row[name], row[name + "_se"] = rate(key, val)
    row["cpu_s"], row["wall_s"] = time.process_time() - c0, time.perf_counter() - t0
    row["episodes_detail"] = episodes
    return row


def table(rows) -> str:
    head = ("| driver | episodes | collision | off-road | red light | waypoints reached | episode length | "
            "return (cutoff 0.25) | return (cutoff 0.5) |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    f = lambda r, k, p=2: f"{r[k]:.{p}f} ± {r[k + '_se']:.{p}f}"
    lines = [f"| {r['driver']} | {r['episodes']} | {f(r, 'collision')} | {f(r, 'offroad')} | {f(r, 'red_light')} | "
             f"{f(r, 'waypoints')} | {f(r, 'length', 1)} | {f(r, 'return_0.25', 0)} | {f(r, 'return_0.5', 0)} |"
             for r in rows]
    return "\n".join([head] + lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="runs/ppo", help="the policy, train.json, eval.json and eval.md go here")
    ap.add_argument("--cpu-minutes", type=float, default=25.0, help="training budget in CPU minutes of this process")
    ap.add_argument("--max-timesteps", type=int, default=10 ** 9, help="also stop after this many env steps")
    ap.add_argument("--max-wall-minutes", type=float, default=math.inf,
                    help="also stop after this much wall time (a busy machine)")
    ap.add_argument("--envs", type=int, default=4)
    ap.add_argument("--n-steps", type=int, default=256, help="PPO rollout length per environment")
    ap.add_argument("--n-epochs", type=int, default=5)
    ap.add_argument("--ego-only", action="store_true", help="train without traffic (evaluation has traffic)")
    ap.add_argument("--model", help="the traffic model (.onnx; default: the embedded default model)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--eval-episodes", type=int, default=10, help="per validation case")
    ap.add_argument("--eval-cases", type=int, nargs="+", help="validation case indices (default: all five)")
    ap.add_argument("--eval-only", action="store_true", help="evaluate the saved policy in --out")
    ap.add_argument("--no-baseline", action="store_true", help="skip Control-ITRA's row")
    a = ap.parse_args()
    torch.set_num_threads(1)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    from stable_baselines3 import PPO
    if not a.eval_only:
        train(a, out)
    policy = PPO.load(out / "ppo_waypoint_suite.zip", device="cpu")
    rows = [evaluate("ppo", policy, a)]
    if not a.no_baseline:
        rows.append(evaluate("control-itra", None, a))
    md = table(rows)
    print(md)
    (out / "eval.json").write_text(json.dumps(rows, indent=1))
    (out / "eval.md").write_text(md + "\n")
    print(f"wrote {out / 'eval.md'}")


if __name__ == "__main__":
    main()
