"""`ReachAvoidEnv`: a Gymnasium environment with the GoalEnv interface over `harness serve env`.

Units are the harness': positions in metres in the robot base frame, the action normalised to
[-1, 1] per axis (times `max_step_m` metres of TCP displacement per step).
"""

from __future__ import annotations

import io
import json
import math
import os
import shutil
import subprocess
from typing import Any, Iterable, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces


def harness_command() -> list[str]:
    """The harness executable: $HARNESS_BIN, else `harness` on the PATH, else the release build
    of this checkout (target/release/harness)."""
    if os.environ.get("HARNESS_BIN"):
        return [os.environ["HARNESS_BIN"]]
    if shutil.which("harness"):
        return ["harness"]
    here = os.path.dirname(os.path.abspath(__file__))
    built = os.path.join(here, "..", "..", "target", "release", "harness")
    if os.path.exists(built):
        return [os.path.normpath(built)]
    raise FileNotFoundError(
        "no harness executable: set HARNESS_BIN, put harness on the PATH "
        "(cargo install --path harness) or build it (cargo build --release)"
    )


class HarnessError(RuntimeError):
    """The harness refused a request or its process went away."""


class ReachAvoidEnv(gym.Env):
    """The reach-avoid task of a scenario file.

    Observation: a dict with `observation` (the scenario's `env.observation` vector, float32),
    `achieved_goal` (TCP position, m) and `desired_goal` (goal position, m). Action: 3 values in
    [-1, 1]. `info` of a step holds the harness' info columns by name (`d_obs`, `contact`, the
    episode's start point, ...) so that hindsight relabelling can recompute rewards with
    `compute_reward`, plus `is_success` (final distance below `success_m`).

    `reset(seed=...)` reseeds the harness' episode generator (Algorithm 1), so the same seed gives
    the same episode; `reset(options={"episode": i})` starts the scenario's test-set episode i.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        scenario: str,
        agent: str | None = None,
        overrides: Sequence[str] = (),
        harness: Sequence[str] | None = None,
    ):
        super().__init__()
        cmd = list(harness) if harness else harness_command()
        cmd += ["serve", "env", os.fspath(scenario)]
        if agent:
            cmd += ["--agent", agent]
        for o in overrides:
            cmd += ["-s", o]
        # Bytes, not text: one write system call per request, no codec on the hot path.
        self._proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, bufsize=0)
        self._stdout = io.BufferedReader(self._proc.stdout)
        # Vectors as hex of little-endian f32: exact, and cheaper to read than number lists.
        hello = self._call({"op": "hello", "encoding": "hex_f32"})
        if hello.get("version") != 1:
            raise HarnessError(f"harness speaks env protocol {hello.get('version')}, this package 1")
        self.spec_info = hello
        self.info_names: list[str] = list(hello["info_names"])
        self.max_step_m: float = float(hello["max_step_m"])
        self.success_m: float = float(hello["success_m"])
        self.n_episodes: int = int(hello["episodes"])
        self._tcp = slice(*hello["layout"]["tcp"])
        self._goal = slice(*hello["layout"]["goal"])
        goal = spaces.Box(-np.inf, np.inf, shape=(hello["goal_dim"],), dtype=np.float32)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(
                    -np.inf, np.inf, shape=(hello["obs_dim"],), dtype=np.float32
                ),
                "achieved_goal": goal,
                "desired_goal": goal,
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(hello["action_dim"],), dtype=np.float32)
        self.episode: dict | None = None

    # -- the pipe ---------------------------------------------------------------------------
    def _call(self, req: dict) -> dict:
        return self._call_line(json.dumps(req), req["op"])

    def _call_line(self, line: str, op: str) -> dict:
        if self._proc is None or self._proc.stdin is None:
            raise HarnessError("the environment is closed")
        try:
            self._proc.stdin.write(line.encode() + b"\n")
            reply = self._stdout.readline()
        except (BrokenPipeError, OSError) as e:
            raise HarnessError(f"harness serve env went away: {e}") from e
        if not reply:
            raise HarnessError(f"harness serve env exited (status {self._proc.poll()})")
        rep = json.loads(reply)
        if not rep.get("ok"):
            raise HarnessError(f"harness refused `{op}`: {rep.get('error')}")
        return rep

    @staticmethod
    def _vec(hex_f32: str) -> np.ndarray:
        # A bytearray, so that the array is writable without a copy.
        return np.frombuffer(bytearray.fromhex(hex_f32), dtype="<f4")

    def _obs(self, o: dict) -> dict[str, np.ndarray]:
        # The goals travel only where they are not the observation's tcp and goal entries.
        v = self._vec(o["observation"])
        a, d = o.get("achieved_goal"), o.get("desired_goal")
        return {
            "observation": v,
            "achieved_goal": self._vec(a) if a is not None else v[self._tcp].copy(),
            "desired_goal": self._vec(d) if d is not None else v[self._goal].copy(),
        }

    # -- Gymnasium --------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        req: dict[str, Any] = {"op": "reset"}
        if seed is not None:
            req["seed"] = int(seed)
        if options and options.get("episode") is not None:
            req["episode"] = int(options["episode"])
        rep = self._call(req)
        self.episode = rep.get("episode")
        return self._obs(rep["obs"]), {"episode": self.episode}

    def step(self, action):
        a = np.asarray(action, dtype=np.float32).ravel().tolist()
        # Written by hand, not by json.dumps: this is the hot path (docs/python.md, overhead).
        line = '{"op":"step","action":[%s]}' % ",".join(map(repr, a))
        rep = self._call_line(line, "step")
        obs = self._obs(rep["obs"])
        info = dict(zip(self.info_names, self._vec(rep["info"]).tolist()))
        g, d = obs["achieved_goal"].tolist(), obs["desired_goal"].tolist()
        info["is_success"] = float(math.dist(g, d) < self.success_m)
        return obs, float(rep["reward"]), bool(rep["terminated"]), bool(rep["truncated"]), info

    def close(self):
        if self._proc is not None:
            try:
                self._call({"op": "stop"})
            except HarnessError:
                pass
            try:
                self._proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self._proc.kill()
            self._proc = None
        super().close()

    # -- GoalEnv ----------------------------------------------------------------------------
    def _rows(self, achieved, desired, info) -> tuple[list, list, list, bool]:
        a = np.asarray(achieved, dtype=np.float32)
        d = np.asarray(desired, dtype=np.float32)
        single = a.ndim == 1
        a, d = a.reshape(-1, a.shape[-1]), d.reshape(-1, d.shape[-1])
        infos: Iterable = [info] if isinstance(info, dict) else list(np.asarray(info, dtype=object).reshape(-1))
        try:
            rows = [[float(i[n]) for n in self.info_names] for i in infos]
        except KeyError as e:
            raise ValueError(
                f"an info dict lacks {e}: the reward needs the info `step` returned "
                f"({', '.join(self.info_names)}); with SB3's HerReplayBuffer pass "
                "replay_buffer_kwargs=dict(copy_info_dict=True)"
            ) from None
        if len(rows) != len(a):
            raise ValueError(f"{len(a)} goals but {len(rows)} info dicts")
        return a.tolist(), d.tolist(), rows, single

    def compute_reward(self, achieved_goal, desired_goal, info):
        """The harness' reward for each (achieved, desired, info) row: a float32 array of shape
        (B,) for batches, a float for one row. Equal to the reward `step` returned when given
        the same goals and the info `step` returned."""
        a, d, rows, single = self._rows(achieved_goal, desired_goal, info)
        r = np.asarray(
            self._call({"op": "compute_reward", "achieved": a, "desired": d, "info": rows})["reward"],
            dtype=np.float32,
        )
        return float(r[0]) if single else r

    def compute_terminated(self, achieved_goal, desired_goal, info):
        """The harness' termination flags, as `compute_reward` computes rewards."""
        a, d, rows, single = self._rows(achieved_goal, desired_goal, info)
        t = np.asarray(
            self._call({"op": "compute_terminated", "achieved": a, "desired": d, "info": rows})[
                "terminated"
            ],
            dtype=bool,
        )
        return bool(t[0]) if single else t

    def compute_truncated(self, achieved_goal, desired_goal, info):
        """Truncation depends on the time limit only, never on the goals: always False."""
        a = np.asarray(achieved_goal)
        return False if a.ndim == 1 else np.zeros(a.shape[0], dtype=bool)
