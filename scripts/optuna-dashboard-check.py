#!/usr/bin/env python3
"""Serve a `harness tune` study with optuna-dashboard's own WSGI app, in process, and read it back
through the dashboard's JSON API (the calls its web page makes), without opening a port.

    python3 -m venv .venv && .venv/bin/pip install -r python/requirements-optuna.txt
    .venv/bin/python scripts/optuna-dashboard-check.py reports/tune/avoider/study.log

Prints what the dashboard lists: the studies, then for the first one its trials per state, how
many have intermediate values and its best trials. Exit 0 when every API call answers 200.
To look at it in a browser instead: `.venv/bin/optuna-dashboard reports/tune/avoider/study.log`.
"""

import io
import json
import sys
from collections import Counter

import optuna_dashboard
from optuna.storages import JournalStorage
from optuna.storages.journal import JournalFileBackend


def main() -> None:
    storage = JournalStorage(JournalFileBackend(sys.argv[1]))
    app = optuna_dashboard.wsgi(storage)

    def get(path: str) -> dict:
        env = {
            "REQUEST_METHOD": "GET", "PATH_INFO": path, "QUERY_STRING": "",
            "SERVER_NAME": "localhost", "SERVER_PORT": "80", "HTTP_HOST": "localhost",
            "wsgi.input": io.BytesIO(b""), "wsgi.errors": sys.stderr, "wsgi.url_scheme": "http",
            "wsgi.version": (1, 0), "wsgi.multithread": False, "wsgi.multiprocess": False,
            "wsgi.run_once": True,
        }
        status = []
        body = b"".join(app(env, lambda s, headers, exc=None: status.append(s)))
        if not status or not status[0].startswith("200"):
            sys.exit(f"GET {path}: {status[:1]} {body[:200]!r}")
        return json.loads(body)

    print(f"optuna-dashboard {optuna_dashboard.__version__}")
    studies = get("/api/studies")["study_summaries"]
    print("studies:", [(s["study_id"], s["study_name"], s["directions"]) for s in studies])
    d = get(f"/api/studies/{studies[0]['study_id']}")
    trials = d["trials"]
    print("trials:", dict(Counter(t["state"] for t in trials)))
    print("with intermediate values:", sum(1 for t in trials if t["intermediate_values"]))
    print("best:", [(t["number"], t["values"]) for t in d["best_trials"]])


if __name__ == "__main__":
    main()
