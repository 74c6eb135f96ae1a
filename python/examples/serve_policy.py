#!/usr/bin/env python3
"""Serve a committed agent's actor (a harness `.safetensors` checkpoint) as an external policy.

The harness starts this script for a `process:` controller or an `[[agents]] process = [...]`
entry and speaks the policy protocol of docs/plugins.md with it (JSON lines on stdin/stdout):

    {"op": "hello", "version": 1, "obs_dim": 17, "act_dim": 3, ...}  ->  {"ok": true, "version": 1}
    {"op": "reset"}                                                   ->  {"ok": true}
    {"op": "act", "obs": [...]}                                       ->  {"ok": true, "action": [...]}
    {"op": "stop"}                                                    ->  {"ok": true}

The network is rebuilt from the checkpoint's manifest (layer sizes and activations) as a
PyTorch `nn.Sequential` of `nn.Linear` layers (--backend torch, the default) or in numpy
(--backend numpy, for machines without PyTorch). Replace `Actor` with your own policy to score
it on any scenario of the harness next to the committed agents.

    python3 serve_policy.py agents/pretrained/avoid.safetensors [--backend numpy]
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np
from safetensors import safe_open


def load(path: str) -> tuple[dict, dict[str, np.ndarray]]:
    """The actor's layer spec and its tensors (`actor.<layer>.weight` [out, in], `.bias`)."""
    with safe_open(path, "np") as f:
        manifest = json.loads(f.metadata()["manifest"])
        spec = dict(manifest["networks"])["actor"]
        tensors = {k: f.get_tensor(k) for k in f.keys() if k.startswith("actor.")}
    return spec, tensors


ACTIVATIONS_NP = {
    "relu": lambda x: np.maximum(x, np.float32(0)),
    "tanh": np.tanh,
    "identity": lambda x: x,
}


class NumpyActor:
    """μ(s) in float32 numpy."""

    def __init__(self, spec: dict, t: dict[str, np.ndarray]):
        n = len(spec["sizes"]) - 1
        self.layers = [(t[f"actor.{i}.weight"], t[f"actor.{i}.bias"]) for i in range(n)]
        self.hidden = ACTIVATIONS_NP[spec["hidden"]]
        self.output = ACTIVATIONS_NP[spec["output"]]
        self.inputs = spec["sizes"][0]

    def __call__(self, obs: list[float]) -> list[float]:
        x = np.asarray(obs, dtype=np.float32)
        for i, (w, b) in enumerate(self.layers):
            x = x @ w.T + b
            x = self.output(x) if i == len(self.layers) - 1 else self.hidden(x)
        return [float(v) for v in x]


class TorchActor:
    """μ(s) as a PyTorch module loaded with `load_state_dict` (the `nn.Linear` layout)."""

    def __init__(self, spec: dict, t: dict[str, np.ndarray]):
        import torch
        from torch import nn

        act = {"relu": nn.ReLU, "tanh": nn.Tanh, "identity": nn.Identity}
        sizes = spec["sizes"]
        layers: list = []
        for i in range(len(sizes) - 1):
            layers.append(nn.Linear(sizes[i], sizes[i + 1]))
            layers.append(act[spec["output" if i == len(sizes) - 2 else "hidden"]]())
        self.net = nn.Sequential(*layers).eval()
        # Sequential numbers Linear layers 0, 2, 4, ...; the checkpoint numbers them 0, 1, 2, ...
        state = {}
        for i in range(len(sizes) - 1):
            state[f"{2 * i}.weight"] = torch.from_numpy(t[f"actor.{i}.weight"].copy())
            state[f"{2 * i}.bias"] = torch.from_numpy(t[f"actor.{i}.bias"].copy())
        self.net.load_state_dict(state)
        torch.set_num_threads(1)
        self.torch = torch
        self.inputs = sizes[0]

    def __call__(self, obs: list[float]) -> list[float]:
        with self.torch.no_grad():
            x = self.torch.tensor(obs, dtype=self.torch.float32).unsqueeze(0)
            return [float(v) for v in self.net(x)[0]]


def serve(actor, stdin=sys.stdin, stdout=sys.stdout) -> None:
    for line in stdin:
        try:
            req = json.loads(line)
            op = req.get("op")
        except json.JSONDecodeError as e:
            rep, op = {"ok": False, "error": f"not JSON: {e}"}, None
        if op == "hello":
            if req.get("obs_dim") != actor.inputs:
                rep = {"ok": False, "error": f"the actor takes {actor.inputs} inputs, asked for {req.get('obs_dim')}"}
            else:
                rep = {"ok": True, "version": 1}
        elif op == "reset":
            rep = {"ok": True}
        elif op == "act":
            rep = {"ok": True, "action": actor(req["obs"])}
        elif op == "stop":
            rep = {"ok": True}
        elif op is not None:
            rep = {"ok": False, "error": f"unknown op {op!r}"}
        stdout.write(json.dumps(rep) + "\n")
        stdout.flush()
        if op == "stop":
            return


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("checkpoint")
    p.add_argument(
        "--backend",
        choices=["torch", "numpy"],
        default=os.environ.get("SERVE_POLICY_BACKEND", "torch"),
        help="network back end (default: $SERVE_POLICY_BACKEND, else torch)",
    )
    a = p.parse_args()
    spec, tensors = load(a.checkpoint)
    actor = TorchActor(spec, tensors) if a.backend == "torch" else NumpyActor(spec, tensors)
    serve(actor)


if __name__ == "__main__":
    main()
