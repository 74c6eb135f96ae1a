#!/usr/bin/env bash
# A one-node Slurm cluster on localhost, for the harness' real-Slurm test (and for trying
# `harness slurm` by hand). Needs root and Debian's packages.
#
#   scripts/slurm-local.sh start   install slurmctld/slurmd/slurm-client/munge if missing,
#                                  write a munge key and /etc/slurm/slurm.conf for this machine
#                                  (its CPUs and memory, no cgroups), start munged, slurmctld
#                                  and slurmd, and wait until the node is idle
#   scripts/slurm-local.sh stop    stop the three daemons (the configuration stays)
#   scripts/slurm-local.sh status  print sinfo
#
# Exit codes: 0 done; 1 not root or a daemon did not come up (its log is printed); 2 usage.
set -euo pipefail

STATE=/var/lib/harness-slurm
CONF=/etc/slurm/slurm.conf

die() {
    echo "slurm-local: $*" >&2
    exit 1
}

install_packages() {
    if command -v slurmctld >/dev/null && command -v slurmd >/dev/null &&
        command -v sbatch >/dev/null && command -v munged >/dev/null; then
        return
    fi
    echo "slurm-local: installing slurmctld slurmd slurm-client munge" >&2
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq >/dev/null || true
    apt-get install -y -qq --no-install-recommends slurmctld slurmd slurm-client munge >/dev/null
}

write_config() {
    local host cpus mem_mb
    host=$(hostname -s)
    cpus=$(nproc)
    # Leave the system some memory; Slurm refuses a node that reports less than configured.
    mem_mb=$(($(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 * 9 / 10))
    mkdir -p /etc/slurm "$STATE/ctld" "$STATE/d" /var/log/slurm
    cat >"$CONF" <<EOF
# Written by scripts/slurm-local.sh: a one-node cluster on localhost, no cgroups.
ClusterName=harness-local
SlurmctldHost=${host}(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
MpiDefault=none
ReturnToService=2
StateSaveLocation=$STATE/ctld
SlurmdSpoolDir=$STATE/d
SlurmctldPidFile=$STATE/slurmctld.pid
SlurmdPidFile=$STATE/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
SchedulerParameters=sched_interval=1
MessageTimeout=30
KillWait=10
NodeName=${host} NodeAddr=127.0.0.1 CPUs=${cpus} RealMemory=${mem_mb} State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP OverSubscribe=NO
EOF
    if [ ! -s /etc/munge/munge.key ]; then
        mkdir -p /etc/munge
        dd if=/dev/urandom of=/etc/munge/munge.key bs=128 count=1 status=none
    fi
    chown munge:munge /etc/munge/munge.key
    chmod 0400 /etc/munge/munge.key
    mkdir -p /run/munge /var/log/munge /var/lib/munge
    chown munge:munge /run/munge /var/log/munge /var/lib/munge
}

start() {
    [ "$(id -u)" = 0 ] || die "needs root (it installs packages and starts daemons)"
    install_packages
    write_config
    if ! pgrep -x munged >/dev/null; then
        runuser -u munge -- /usr/sbin/munged
    fi
    pgrep -x slurmctld >/dev/null || /usr/sbin/slurmctld
    pgrep -x slurmd >/dev/null || /usr/sbin/slurmd
    local host
    host=$(hostname -s)
    for _ in $(seq 60); do
        if sinfo -h -n "$host" -o '%t' 2>/dev/null | grep -qE '^(idle|mix|alloc)'; then
            echo "slurm-local: node $host up ($(nproc) CPUs)" >&2
            return
        fi
        sleep 1
    done
    tail -20 /var/log/slurm/slurmctld.log /var/log/slurm/slurmd.log >&2 || true
    die "the node did not come up within 60 s"
}

stop() {
    for d in slurmd slurmctld munged; do
        pkill -x "$d" 2>/dev/null || true
    done
    for _ in $(seq 20); do
        running=0
        for d in slurmd slurmctld munged; do
            pgrep -x "$d" >/dev/null && running=1
        done
        [ "$running" = 0 ] && return 0
        sleep 0.5
    done
    for d in slurmd slurmctld munged; do
        pkill -9 -x "$d" 2>/dev/null || true
    done
}

case "${1:-}" in
start) start ;;
stop) stop ;;
status) sinfo ;;
*)
    echo "usage: $0 start|stop|status" >&2
    exit 2
    ;;
esac
