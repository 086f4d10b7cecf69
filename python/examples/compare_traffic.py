"""How the gym's traffic drives: the same waypoint-suite starts (TorchDriveEnv's
~90 cars a scene) with traffic="model" and traffic="rules", the ego braking
to a stop so that it stays out of the way, and for each the share of
traffic cars that left the road, collided (with anything but the ego) or
ran a red light after the first 2 s (starts place cars on red stop lines and
next to each other), their mean speed, and the CPU per environment step.

    python python/examples/compare_traffic.py --episodes 6 --steps 150
"""
from __future__ import annotations

import argparse
import time

import numpy as np

import citra.gym as cg


def run(traffic: str, episodes: int, steps: int, split: str, settle: int = 20) -> dict:
    env = cg.WaypointSuiteEnv(split, traffic=traffic)
    cars = off = hit = red = 0
    speeds, cpu, env_steps = [], 0.0, 0
    for seed in range(episodes):
        env.reset(seed=seed)
        traffic_ids = {o["id"] for o in env.others if o.get("traffic")}
        bad = {"off": set(), "hit": set(), "red": set()}
        for t in range(steps):
            c0 = time.process_time()
            env.step([-2.0, 0.0])
            cpu += time.process_time() - c0
            env_steps += 1
            if t < settle:
                continue
            for r in env._scene.agents():
                if r.id in traffic_ids:
                    if r.off_road:
                        bad["off"].add(r.id)
                    if r.collision and r.collided_with != env.ego:
                        bad["hit"].add(r.id)
                    if r.red_light:
                        bad["red"].add(r.id)
        speeds += [env._scene.agent(i).state.speed for i in traffic_ids]
        cars += len(traffic_ids)
        off, hit, red = off + len(bad["off"]), hit + len(bad["hit"]), red + len(bad["red"])
    env.close()
    return {"traffic": traffic, "cars": cars, "off_road": off / cars, "collided": hit / cars, "ran_red": red / cars,
            "mean_speed_at_end": float(np.mean(speeds)), "cpu_ms_per_env_step": 1e3 * cpu / env_steps}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=6, help="seeds 0 .. N-1 (the same starts for both)")
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--split", default="training", choices=["training", "validation"])
    ap.add_argument("--traffic", nargs="+", default=["model", "rules"], choices=["model", "rules"])
    a = ap.parse_args()
    print(f"model {cg.default_model().variant}, split {a.split}, {a.episodes} episodes of {a.steps} steps")
    print("| traffic | cars | left the road | collided | ran a red light | mean speed at the end (m/s) | CPU ms per env step |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for traffic in a.traffic:
        r = run(traffic, a.episodes, a.steps, a.split)
        print(f"| {r['traffic']} | {r['cars']} | {r['off_road']:.3f} | {r['collided']:.3f} | {r['ran_red']:.3f} | "
              f"{r['mean_speed_at_end']:.1f} | {r['cpu_ms_per_env_step']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
