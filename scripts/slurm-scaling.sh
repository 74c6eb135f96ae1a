#!/usr/bin/env bash
# Measures the Slurm path against a one-machine sweep (docs/cluster.md): a scenario's sweep
# with `harness sweep --jobs 1` and `--jobs 2`, then through `harness slurm --submit` as
# TASKS array tasks with 1 and with 2 running at once, each timed from submission until the
# merge job is done. Prints one JSON object: wall times (s), the ratio 1 → 2 concurrent tasks,
# and the Slurm path's overhead per job against `harness sweep --jobs 1`.
#
#   scripts/slurm-local.sh start
#   scripts/slurm-scaling.sh [SCENARIO] [TASKS] [REPEATS]   # default scenarios/smoke.toml 4 3
#
# Needs a built `target/release/harness` (or HARNESS=path) and a running Slurm.
set -euo pipefail
cd "$(dirname "$0")/.."
SCENARIO=${1:-scenarios/smoke.toml}
TASKS=${2:-4}
REPEATS=${3:-3}
HARNESS=${HARNESS:-target/release/harness}
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT

now() { date +%s.%N; }
calc() { awk "BEGIN { printf \"%.3f\", $1 }"; }

local_run() { # jobs → seconds
    local t0
    rm -rf "$WORK/local"
    t0=$(now)
    CI=true "$HARNESS" sweep "$SCENARIO" --out "$WORK/local" --name s --jobs "$1" --no-figures >/dev/null 2>&1
    calc "$(now) - $t0"
}

slurm_run() { # concurrent tasks → seconds
    local t0 ids
    rm -rf "$WORK/slurm"
    t0=$(now)
    ids=$("$HARNESS" slurm "$SCENARIO" --out "$WORK/slurm" --name s --tasks "$TASKS" \
        --max-concurrent "$1" --submit 2>/dev/null)
    while [ -n "$(squeue -h -j "${ids// /,}" -o %i 2>/dev/null)" ]; do sleep 0.2; done
    [ -f "$WORK/slurm/runs/s/report.md" ] || {
        echo "the merge job did not finish: $(cat "$WORK"/slurm/logs/merge-*.out)" >&2
        exit 1
    }
    calc "$(now) - $t0"
}

median() { printf '%s\n' "$@" | sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }

declare -a L1 L2 S1 S2
for _ in $(seq "$REPEATS"); do
    L1+=("$(local_run 1)")
    L2+=("$(local_run 2)")
    S1+=("$(slurm_run 1)")
    S2+=("$(slurm_run 2)")
done
jobs=$(CI=true "$HARNESS" sweep "$SCENARIO" --out "$WORK/dry" --dry-run 2>/dev/null | grep -c ' -> ' || true)
l1=$(median "${L1[@]}")
l2=$(median "${L2[@]}")
s1=$(median "${S1[@]}")
s2=$(median "${S2[@]}")
cat <<EOF
{
  "scenario": "$SCENARIO",
  "jobs": $jobs,
  "array_tasks": $TASKS,
  "repeats": $REPEATS,
  "cpus": $(nproc),
  "sweep_jobs1_s": $l1,
  "sweep_jobs2_s": $l2,
  "slurm_concurrent1_s": $s1,
  "slurm_concurrent2_s": $s2,
  "slurm_speedup_1_to_2": $(calc "$s1 / $s2"),
  "sweep_speedup_1_to_2": $(calc "$l1 / $l2"),
  "slurm_overhead_per_job_s": $(calc "($s1 - $l1) / $jobs")
}
EOF
