#!/usr/bin/env bash
# A single-node Slurm cluster on this machine, from Debian's packages (slurm-wlm, munge),
# for running `bench sweep` shards as a job array (see docs/sweep.md).
#
#   scripts/slurm/cluster.sh up      install if missing, write the config, start munged,
#                                    slurmctld and slurmd, wait until the node is idle
#   scripts/slurm/cluster.sh down    stop slurmd, slurmctld and munged
#   scripts/slurm/cluster.sh status  sinfo
#
# Needs root (it writes /etc/slurm/slurm.conf and starts daemons). Any failure exits
# non-zero with a message saying what failed: never a silent skip.
# Works without systemd (daemons started directly, pid files in /run).
set -euo pipefail

die() { echo "slurm cluster: $*" >&2; exit 1; }

STATE=/var/lib/bench-slurm
CONF=/etc/slurm/slurm.conf

install() {
    if command -v slurmctld >/dev/null && command -v slurmd >/dev/null \
        && command -v munged >/dev/null && command -v sbatch >/dev/null; then
        return
    fi
    command -v apt-get >/dev/null || die "slurmctld/slurmd/munged not installed and no apt-get to install slurm-wlm munge"
    echo "installing slurm-wlm munge" >&2
    { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge; } >&2 \
        || die "apt-get install slurm-wlm munge failed"
    command -v slurmctld >/dev/null || die "slurm-wlm installed but slurmctld is not on PATH"
}

start_munge() {
    if pgrep -u munge -x munged >/dev/null; then return; fi
    mkdir -p /run/munge /var/log/munge /var/lib/munge /etc/munge
    chown munge:munge /run/munge /var/log/munge /var/lib/munge /etc/munge
    chmod 0755 /run/munge
    if [ ! -s /etc/munge/munge.key ]; then
        if command -v mungekey >/dev/null; then
            mungekey -c -f -k /etc/munge/munge.key >&2 || die "mungekey -c failed"
        else
            dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
        fi
    fi
    chown munge:munge /etc/munge/munge.key
    chmod 0600 /etc/munge/munge.key
    runuser -u munge -- munged || die "munged did not start (see /var/log/munge/munged.log)"
    for _ in $(seq 50); do
        munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && return
        sleep 0.1
    done
    die "munged started but munge -n | unmunge fails"
}

write_conf() {
    local host node
    host=$(hostname -s)
    # The node's own description (CPUs, sockets, cores, memory as slurmd sees them),
    # plus its address; a RealMemory above what slurmd detects would drain the node.
    node=$(slurmd -C | head -1) || die "slurmd -C failed"
    [[ $node == NodeName=* ]] || die "slurmd -C printed no NodeName line: $node"
    mkdir -p /etc/slurm "$STATE/ctld" "$STATE/d" /var/log/slurm
    cat > "$CONF" <<CONF
# Written by scripts/slurm/cluster.sh: a single-node cluster for bench sweep shards.
ClusterName=bench
SlurmctldHost=${host}(127.0.0.1)
AuthType=auth/munge
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
ReturnToService=2
SlurmUser=root
StateSaveLocation=$STATE/ctld
SlurmdSpoolDir=$STATE/d
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
SchedulerType=sched/backfill
# A merge whose array failed is cancelled (sbatch --wait then fails) instead of pending.
SchedulerParameters=kill_invalid_depend
MpiDefault=none
${node} NodeAddr=127.0.0.1
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
}

up() {
    [ "$(id -u)" = 0 ] || die "must run as root (writes $CONF, starts daemons)"
    install
    start_munge
    if pgrep -x slurmctld >/dev/null || pgrep -x slurmd >/dev/null; then
        down_slurm
    fi
    write_conf
    slurmctld || die "slurmctld did not start (see /var/log/slurm/slurmctld.log)"
    slurmd || die "slurmd did not start (see /var/log/slurm/slurmd.log)"
    local state=""
    for _ in $(seq 150); do
        state=$(sinfo -h -o %T 2>/dev/null | head -1 || true)
        [ "$state" = idle ] && { echo "slurm cluster up: node $(hostname -s) idle" >&2; return; }
        sleep 0.2
    done
    die "node not idle after 30 s (sinfo: '${state}'); see /var/log/slurm/"
}

stop_pidfile() {
    local f=$1 pid
    [ -s "$f" ] || return 0
    pid=$(cat "$f")
    kill "$pid" 2>/dev/null || { rm -f "$f"; return 0; }
    for _ in $(seq 100); do
        kill -0 "$pid" 2>/dev/null || { rm -f "$f"; return 0; }
        sleep 0.1
    done
    kill -9 "$pid" 2>/dev/null || true
    rm -f "$f"
}

down_slurm() {
    stop_pidfile /run/slurmd.pid
    stop_pidfile /run/slurmctld.pid
}

down() {
    down_slurm
    if [ -s /run/munge/munged.pid ]; then stop_pidfile /run/munge/munged.pid; fi
    echo "slurm cluster down" >&2
}

case "${1:-}" in
    up) up ;;
    down) down ;;
    status) sinfo ;;
    *) echo "usage: $0 up|down|status" >&2; exit 2 ;;
esac
