"""The harness' reach-avoid environment as a Gymnasium goal-conditioned environment.

The environment runs in the harness (`harness serve env SCENARIO`, JSON lines over a pipe),
so observations, rewards and episodes are the harness' own, bit for bit. See docs/python.md.
"""

from .env import ReachAvoidEnv, harness_command

__all__ = ["ReachAvoidEnv", "harness_command"]
