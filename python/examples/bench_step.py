#!/usr/bin/env python3
"""The Python environment's step overhead over the harness' own step, in one invocation.

    python3 python/examples/bench_step.py [SCENARIO] [--steps 20000] [--repeats 5]

Runs `harness bench env` (kinematic, ground-truth d_obs) on SCENARIO's env, then the same loop
through `ReachAvoidEnv` (random actions, a new Algorithm-1 episode whenever one ends), and prints
JSON: the median microseconds per step of each (resets timed apart, as the harness' bench
does), and the difference (the pipe, JSON and Python).
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from reach_avoid_gym import ReachAvoidEnv, harness_command  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", nargs="?", default="scenarios/paper/table1.toml")
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--repeats", type=int, default=5)
    a = p.parse_args()

    rust = json.loads(
        subprocess.run(
            harness_command()
            + ["bench", "env", "--json", "--mode", "kinematic", "--scenario", a.scenario]
            + ["--steps", str(a.steps), "--repeats", str(a.repeats)],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
    )
    rust_us = next(r["us_per_step"] for r in rust["results"] if r["d_obs_source"] == "ground_truth")

    env = ReachAvoidEnv(a.scenario, overrides=["env.observation.d_obs_source=\"ground_truth\""])
    rng = np.random.default_rng(7)
    per_repeat, per_reset = [], []
    env.reset(seed=7)
    for _ in range(a.repeats):
        actions = rng.uniform(-1, 1, size=(a.steps, 3)).astype(np.float32)
        stepping = resetting = 0.0
        resets = 0
        for act in actions:
            t0 = time.perf_counter()
            _, _, term, trunc, _ = env.step(act)
            t1 = time.perf_counter()
            stepping += t1 - t0
            if term or trunc:
                env.reset()
                resetting += time.perf_counter() - t1
                resets += 1
        per_repeat.append(stepping / a.steps * 1e6)
        per_reset.append(resetting / max(resets, 1) * 1e6)
    env.close()
    py_us = statistics.median(per_repeat)
    print(
        json.dumps(
            {
                "bench": "python_env_step",
                "scenario": a.scenario,
                "steps": a.steps,
                "repeats": a.repeats,
                "harness_us_per_step": rust_us,
                "python_us_per_step": py_us,
                "python_repeats_us_per_step": per_repeat,
                "harness_us_per_reset": next(
                    r["us_per_reset"] for r in rust["results"] if r["d_obs_source"] == "ground_truth"
                ),
                "python_us_per_reset": statistics.median(per_reset),
                "overhead_us_per_step": py_us - rust_us,
                "python": sys.version.split()[0],
                "numpy": np.__version__,
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
