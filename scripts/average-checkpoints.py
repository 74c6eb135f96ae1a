#!/usr/bin/env python3
"""Averages the weights of checkpoints of one training run (the same networks at several
steps, e.g. those `keep_checkpoints = true` writes) into one checkpoint the harness loads.

    python3 scripts/average-checkpoints.py --out avg.safetensors a.safetensors b.safetensors ...

Every tensor of the output is the element-wise mean of that tensor over the inputs (float32,
summed in float64). The inputs must hold the same tensors with the same shapes. The manifest is
the last input's, with `config.averaged_from` listing each input's file name and steps. The
standard library only: the safetensors layout is an 8-byte little-endian header length, a JSON
header naming each tensor's dtype, shape and byte range, then the bytes.
"""

import argparse
import json
import os
import struct
import sys
import tempfile
from array import array


def read(path):
    """(header without metadata, metadata, {name: array of floats}) of a safetensors file."""
    with open(path, "rb") as f:
        data = f.read()
    if len(data) < 8:
        raise ValueError(f"{path}: too short for a safetensors file")
    (n,) = struct.unpack("<Q", data[:8])
    header = json.loads(data[8 : 8 + n])
    meta = header.pop("__metadata__", {})
    body = data[8 + n :]
    tensors = {}
    for name, t in header.items():
        if t["dtype"] != "F32":
            raise ValueError(f"{path}: tensor {name} is {t['dtype']}, expected F32")
        a = array("f")
        begin, end = t["data_offsets"]
        a.frombytes(body[begin:end])
        if sys.byteorder != "little":
            a.byteswap()
        tensors[name] = a
    return header, meta, tensors


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, help="checkpoint to write")
    p.add_argument("inputs", nargs="+", help="checkpoints of one run")
    args = p.parse_args()
    runs = [read(path) for path in args.inputs]
    header, meta, _ = runs[-1]
    for path, (h, _, _) in zip(args.inputs, runs):
        shapes = {k: v["shape"] for k, v in h.items()}
        if shapes != {k: v["shape"] for k, v in header.items()}:
            sys.exit(f"{path}: its tensors differ from {args.inputs[-1]}'s")
    manifest = json.loads(meta["manifest"])
    manifest["config"]["averaged_from"] = [
        {"file": os.path.basename(path), "steps": json.loads(m["manifest"])["steps"]}
        for path, (_, m, _) in zip(args.inputs, runs)
    ]
    out_header, body, offset = {}, bytearray(), 0
    for name in sorted(header):
        mean = array("f", (sum(v) / len(runs) for v in zip(*(r[2][name] for r in runs))))
        if sys.byteorder != "little":
            mean.byteswap()
        raw = mean.tobytes()
        out_header[name] = {
            "dtype": "F32",
            "shape": header[name]["shape"],
            "data_offsets": [offset, offset + len(raw)],
        }
        body += raw
        offset += len(raw)
    out_header["__metadata__"] = {"manifest": json.dumps(manifest)}
    text = json.dumps(out_header, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 8)
    folder = os.path.dirname(os.path.abspath(args.out))
    with tempfile.NamedTemporaryFile(dir=folder, delete=False) as f:
        f.write(struct.pack("<Q", len(text)) + text + bytes(body))
    os.replace(f.name, args.out)


if __name__ == "__main__":
    main()
