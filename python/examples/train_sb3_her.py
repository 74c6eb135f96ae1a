#!/usr/bin/env python3
"""Train Stable-Baselines3 DDPG + HER on the harness' environment, and show that it learned.

    pip install -r python/requirements-sb3.txt
    python3 python/examples/train_sb3_her.py [--steps 5000] [--scenario scenarios/quickstart.toml]

The environment is `ReachAvoidEnv` (the harness' own simulation over a pipe) with the
scenario's agent `reach` (Agent#2: reward d_tr, no obstacle). HER relabels with the
environment's `compute_reward`, which is the harness' reward. Before and after training the
deterministic policy is scored on the scenario's test-set episodes (mean final distance to the
goal, mm); a JSON line says both and whether training improved it (`learned`: the error at
least halved). `--learning-rate 0` is the crippled control: the same run without learning. Save the policy with
--save and score it with the harness as a `process:` controller (docs/python.md).
"""

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from reach_avoid_gym import ReachAvoidEnv  # noqa: E402


def score(model, env: ReachAvoidEnv, episodes: int) -> float:
    """Mean final TCP–goal distance (mm) over the first test-set episodes."""
    errors = []
    for i in range(min(episodes, env.n_episodes)):
        obs, _ = env.reset(options={"episode": i})
        done = False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, term, trunc, _ = env.step(action)
            done = term or trunc
        errors.append(float(np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"])) * 1e3)
    return float(np.mean(errors))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="scenarios/quickstart.toml")
    p.add_argument("--agent", default="reach")
    p.add_argument("--steps", type=int, default=5000)
    p.add_argument("--episodes", type=int, default=20, help="test-set episodes scored")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--save", help="write the trained model here (.zip)")
    p.add_argument(
        "--learning-rate",
        type=float,
        default=1e-3,
        help="Adam step size; 0 is the crippled control that must not learn",
    )
    a = p.parse_args()

    from stable_baselines3 import DDPG, HerReplayBuffer
    from stable_baselines3.common.noise import NormalActionNoise

    env = ReachAvoidEnv(a.scenario, agent=a.agent)
    model = DDPG(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        # The reward needs the step's info (d_obs, contact, the start point): keep it for HER.
        replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future", copy_info_dict=True),
        action_noise=NormalActionNoise(np.zeros(3), 0.2 * np.ones(3)),
        learning_starts=500,
        batch_size=256,
        gamma=0.95,
        learning_rate=a.learning_rate,
        policy_kwargs=dict(net_arch=[256, 256, 256]),
        seed=a.seed,
        verbose=0,
    )
    t0 = time.time()
    before = score(model, env, a.episodes)
    model.learn(total_timesteps=a.steps)
    after = score(model, env, a.episodes)
    if a.save:
        model.save(a.save)
    env.close()
    print(
        json.dumps(
            {
                "scenario": a.scenario,
                "agent": a.agent,
                "steps": a.steps,
                "learning_rate": a.learning_rate,
                "seconds": round(time.time() - t0, 1),
                "final_error_mm_before": before,
                "final_error_mm_after": after,
                "learned": after < 0.5 * before,
            }
        )
    )


if __name__ == "__main__":
    main()
