"""The harness' reach-avoid environment as a Gymnasium goal-conditioned environment.

The environment runs in the harness (`harness serve env SCENARIO`, JSON lines over a pipe),
so observations, rewards and episodes are the harness' own, bit for bit. See docs/python.md.

Importing the package registers the Gymnasium id `ReachAvoid-v0` (keyword arguments: `scenario`,
and optionally `agent`, `overrides`, `harness`), so both of these work:

    gymnasium.make("reach_avoid_gym:ReachAvoid-v0", scenario="scenarios/paper/table1.toml")
    import reach_avoid_gym; gymnasium.make("ReachAvoid-v0", scenario=...)
"""

import gymnasium

from .env import ReachAvoidEnv, harness_command

__all__ = ["ReachAvoidEnv", "harness_command", "ENV_ID"]

#: The Gymnasium id of the task; the episode's time limit is the scenario's (`max_steps`), kept
#: by the harness, so no TimeLimit wrapper is added.
ENV_ID = "ReachAvoid-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="reach_avoid_gym.env:ReachAvoidEnv")
