#!/usr/bin/env python3
"""Checks the installed package as a Gymnasium user meets it (`pip install ./python`).

    python3 make_check.py SCENARIO

Makes the environment by its Gymnasium id twice — `reach_avoid_gym:ReachAvoid-v0` (Gymnasium
imports the package) and, after the import, `ReachAvoid-v0` with `agent=` — runs Gymnasium's
`check_env` on it and one step, and prints one JSON line: where the package was imported from,
the observation size and the step's reward. Run it outside the checkout so that the installed
package, not python/, is what is imported.
"""

import json
import sys

import gymnasium as gym
from gymnasium.utils.env_checker import check_env


def main() -> None:
    scenario = sys.argv[1]
    env = gym.make("reach_avoid_gym:ReachAvoid-v0", scenario=scenario)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()

    import reach_avoid_gym

    assert reach_avoid_gym.ENV_ID in gym.registry, "importing the package registers the id"
    env = gym.make("ReachAvoid-v0", scenario=scenario, agent="reach")
    obs, _ = env.reset(seed=0)
    _, reward, _, _, _ = env.step(env.action_space.sample())
    env.close()
    print(json.dumps({
        "module": reach_avoid_gym.__file__,
        "obs_dim": int(obs["observation"].shape[0]),
        "reward": float(reward),
    }))


if __name__ == "__main__":
    main()
