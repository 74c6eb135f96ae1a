#!/usr/bin/env python3
"""Load a study written by `harness tune` with Optuna itself, and print what Optuna sees.

    python3 -m venv .venv && .venv/bin/pip install optuna==5.1.0
    .venv/bin/python scripts/optuna-load.py runs/tune-potential-field/study.log [STUDY]

Prints Optuna's version, the number of trials per state, the best trial (number, value,
parameters) and the intermediate values of the trials that have them; then asks Optuna's own
TPESampler for one more trial on top of the harness' history (and does not run it), as a check
that the distributions are Optuna's. Exit 0 when the study loads.
"""

import sys
from collections import Counter

import optuna
from optuna.storages import JournalStorage
from optuna.storages.journal import JournalFileBackend


def main() -> None:
    path = sys.argv[1]
    storage = JournalStorage(JournalFileBackend(path))
    names = [s.study_name for s in optuna.get_all_study_summaries(storage)]
    name = sys.argv[2] if len(sys.argv) > 2 else names[0]
    study = optuna.load_study(study_name=name, storage=storage)
    print(f"optuna {optuna.__version__}: study {name!r}, direction {study.direction.name}")
    print("trials:", dict(Counter(t.state.name for t in study.trials)))
    b = study.best_trial
    print(f"best: trial {b.number}, value {b.value}")
    for k, v in b.params.items():
        print(f"  {k} = {v}")
    with_steps = [t for t in study.trials if t.intermediate_values]
    for t in with_steps[:5]:
        print(f"intermediate values of trial {t.number}: {t.intermediate_values}")
    print(f"trials with intermediate values: {len(with_steps)}")
    # Optuna's TPE on the harness' history, in memory: the study file is not touched.
    copy = optuna.create_study(direction=study.direction, sampler=optuna.samplers.TPESampler(seed=0))
    copy.add_trials(study.trials)
    t = copy.ask({k: v for k, v in b.distributions.items()})
    print(f"Optuna's TPE would try next: {t.params}")


if __name__ == "__main__":
    main()
