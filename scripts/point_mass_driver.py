#!/usr/bin/env python3
"""A minimal external-process driver for `[backend] kind = "process"` (docs/plugins.md): a point
mass that goes wherever it is sent, with no obstacles. It shows the whole protocol in 20 lines;
a real driver replaces the three marked lines with calls to its robot."""
import json
import sys

tcp = [0.0, 0.0, 0.0]


def reply(**fields):
    print(json.dumps({"ok": True, **fields}), flush=True)


def state(dof):
    return {"tcp_m": tcp, "tcp_xyzw": [0.0, 0.0, 0.0, 1.0], "vel_mps": [0.0, 0.0, 0.0],
            "q": [0.0] * dof,
            "truth": {"d_obs_m": 1.5, "contact": False, "clearance_m": 1.5, "present": 0,
                      "obstacle_vec_m": [0.0, 0.0, 0.0]}}


dof = 6
for line in sys.stdin:
    req = json.loads(line)
    op = req["op"]
    if op == "hello":
        dof = req["dof"]
        reply(version=1, name="point mass (scripts/point_mass_driver.py)")
    elif op == "reset":
        tcp = list(req["start_m"])  # robot: move to the start and wait until at rest
        reply(state=state(dof))
    elif op == "step":
        tcp = list(req["target_m"])  # robot: move towards the target for one control period
        reply(state=state(dof))
    elif op == "state":
        reply(state=state(dof))  # robot: read the current state
    elif op == "stop":
        reply()
        break
    else:
        print(json.dumps({"ok": False, "error": f"unknown op {op!r}"}), flush=True)
