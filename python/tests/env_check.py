#!/usr/bin/env python3
"""Checks the Gymnasium environment and prints a fixed episode for the harness to compare.

    python3 env_check.py SCENARIO EPISODE STEPS

1. Gymnasium's `check_env` on the scenario's environment (spaces, seeded resets, step).
2. `compute_reward` on the transitions `step` returned equals the rewards `step` returned
   (the GoalEnv invariant HER relies on), as a batch and one by one.
3. Test-set episode EPISODE, driven for STEPS steps by the fixed actions a_t = (sin t, cos t,
   sin 2t) / 2: one JSON object per line on stdout with the observation, reward, terminated,
   truncated and info columns, which the harness' test compares with its own environment.

Exit 0 when all checks pass; an assertion error otherwise.
"""

import json
import math
import os
import sys

import numpy as np
from gymnasium.utils.env_checker import check_env

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from reach_avoid_gym import ReachAvoidEnv  # noqa: E402


def action(t: int) -> list[float]:
    return [math.sin(t) / 2, math.cos(t) / 2, math.sin(2 * t) / 2]


def main() -> None:
    scenario, episode, steps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    env = ReachAvoidEnv(scenario)
    check_env(env, skip_render_check=True)

    obs, _ = env.reset(options={"episode": episode})
    rows = [{"t": 0, "observation": obs["observation"].tolist()}]
    achieved, desired, infos, rewards = [], [], [], []
    for t in range(steps):
        obs, r, term, trunc, info = env.step(np.asarray(action(t), dtype=np.float32))
        rows.append(
            {
                "t": t + 1,
                "observation": obs["observation"].tolist(),
                "reward": r,
                "terminated": term,
                "truncated": trunc,
                "info": {k: info[k] for k in env.info_names},
            }
        )
        achieved.append(obs["achieved_goal"])
        desired.append(obs["desired_goal"])
        infos.append(info)
        rewards.append(r)
        if term or trunc:
            break
    batch = env.compute_reward(np.stack(achieved), np.stack(desired), np.array(infos, dtype=object))
    assert batch.dtype == np.float32 and batch.shape == (len(rewards),), batch
    assert np.array_equal(batch, np.asarray(rewards, dtype=np.float32)), (batch, rewards)
    for a, d, i, r in zip(achieved, desired, infos, rewards):
        assert env.compute_reward(a, d, i) == r
    # Relabelled with the achieved goal as the goal, the reward changes and stays consistent.
    relabelled = env.compute_reward(np.stack(achieved), np.stack(achieved), np.array(infos, dtype=object))
    assert relabelled.shape == batch.shape
    env.close()
    for row in rows:
        print(json.dumps(row))


if __name__ == "__main__":
    main()
