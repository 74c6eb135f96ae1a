#!/usr/bin/env python3
"""Load a study written by `harness tune` with Optuna itself, and print what Optuna sees.

    python3 -m venv .venv && .venv/bin/pip install -r python/requirements-optuna.txt
    .venv/bin/python scripts/optuna-load.py runs/tune-potential-field/study.log [STUDY]
        [--median-pruner N_STARTUP N_WARMUP INTERVAL]

Prints Optuna's version, the number of trials per state, the best trial (number, value,
parameters) and the intermediate values of the trials that have them; then asks Optuna's own
TPESampler for one more trial on top of the harness' history (and does not run it), as a check
that the distributions are Optuna's. Exit 0 when the study loads.

With --median-pruner (the study's `[tune.pruner]` settings), Optuna's own MedianPruner judges
every intermediate value of the study again, against the trials complete before it (a study run
with --jobs 1), and the script says at how many steps it agrees with the harness: pruned at a
pruned trial's last step, not pruned anywhere else. Exit 1 on a disagreement.
"""

import copy as copying
import sys
from collections import Counter

import optuna
from optuna.storages import JournalStorage
from optuna.storages.journal import JournalFileBackend


def median_check(study, n_startup: int, n_warmup: int, interval: int) -> bool:
    """Optuna's MedianPruner on every intermediate value; True when it agrees everywhere."""
    pruner = optuna.pruners.MedianPruner(
        n_startup_trials=n_startup, n_warmup_steps=n_warmup, interval_steps=interval
    )
    trials = sorted(study.trials, key=lambda t: t.number)
    judged = agree = 0
    for k, t in enumerate(trials):
        if not t.intermediate_values:
            continue
        before = optuna.create_study(direction=study.direction)
        before.add_trials([u for u in trials[:k] if u.state == optuna.trial.TrialState.COMPLETE])
        steps = sorted(t.intermediate_values)
        for i, step in enumerate(steps):
            partial = copying.deepcopy(t)
            partial.intermediate_values = {s: t.intermediate_values[s] for s in steps[: i + 1]}
            optuna_prunes = pruner.prune(before, partial)
            harness_pruned = t.state == optuna.trial.TrialState.PRUNED and i == len(steps) - 1
            judged += 1
            agree += optuna_prunes == harness_pruned
            if optuna_prunes != harness_pruned:
                print(f"  trial {t.number} step {step}: Optuna prunes {optuna_prunes}, "
                      f"the harness pruned {harness_pruned}")
    pruned = sum(t.state == optuna.trial.TrialState.PRUNED for t in trials)
    print(f"Optuna's MedianPruner agrees with the harness at {agree} of {judged} judged steps "
          f"({pruned} trials pruned)")
    return agree == judged


def main() -> None:
    args = sys.argv[1:]
    median = None
    if "--median-pruner" in args:
        i = args.index("--median-pruner")
        median = [int(v) for v in args[i + 1 : i + 4]]
        args = args[:i] + args[i + 4 :]
    path = args[0]
    storage = JournalStorage(JournalFileBackend(path))
    names = [s.study_name for s in optuna.get_all_study_summaries(storage)]
    name = args[1] if len(args) > 1 else names[0]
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
    if median is not None and not median_check(study, *median):
        sys.exit(1)


if __name__ == "__main__":
    main()
