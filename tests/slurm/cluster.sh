#!/usr/bin/env bash
# A single-node SLURM cluster on this host, for `make slurm-check`:
#   tests/slurm/cluster.sh start DIR   install (Debian's slurm-wlm and munge, as root, when missing),
#                                      write DIR/slurm.conf for this host's CPUs and memory, start
#                                      munged, slurmctld and slurmd, wait until sinfo shows the node idle
#   tests/slurm/cluster.sh stop DIR    stop the daemons that `start` started, by their pid files
# Everything lives under DIR (config, state, logs, pid files): nothing of a cluster that this
# machine may already have is touched. Clients find the cluster through SLURM_CONF=DIR/slurm.conf.
set -euo pipefail
action=${1:?usage: cluster.sh start|stop DIR}
dir=$(realpath -m "${2:?usage: cluster.sh start|stop DIR}")

say() { echo "slurm-check: $*"; }
die() { echo "slurm-check: $*" >&2; exit 1; }

stop() {
  local stopped=0
  for name in slurmd slurmctld munged; do
    local pidfile="$dir/$name.pid"
    [ -f "$pidfile" ] || continue
    local pid; pid=$(cat "$pidfile" 2>/dev/null || true)
    if [ -n "$pid" ] && kill -0 "$pid" 2>/dev/null; then
      kill "$pid" 2>/dev/null || true
      for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
      kill -0 "$pid" 2>/dev/null && kill -9 "$pid" 2>/dev/null || true
      stopped=$((stopped + 1))
    fi
    rm -f "$pidfile"
  done
  say "stopped $stopped daemons ($dir)"
}

install() {
  command -v slurmctld >/dev/null && command -v slurmd >/dev/null && command -v munged >/dev/null && return
  [ "$(id -u)" = 0 ] || die "slurm-wlm and munge are not installed, and installing them needs root (apt-get install slurm-wlm munge)"
  say "installing Debian's slurm-wlm and munge"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq >/dev/null || die "apt-get update failed"
  apt-get install -y -qq slurm-wlm munge >/dev/null || die "apt-get install slurm-wlm munge failed"
}

start() {
  install
  [ "$(id -u)" = 0 ] || die "the daemons run as root here (slurmd must); run as root or on a real cluster"
  stop >/dev/null
  mkdir -p "$dir"/{state,spool,log,munge}
  chown munge:munge "$dir/munge"; chmod 700 "$dir/munge"
  local host node
  host=$(hostname -s)
  node=$(slurmd -C | head -1)  # NodeName=<host> CPUs=... RealMemory=...: this host as slurmd sees it
  [ -n "$node" ] || die "slurmd -C did not describe this host"
  cat > "$dir/slurm.conf" <<CONF
# written by tests/slurm/cluster.sh: a single-node cluster on $host
ClusterName=atpid-check
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$dir/munge/munge.socket
CredType=cred/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
SlurmctldPort=${ATPID_SLURMCTLD_PORT:-6817}
SlurmdPort=${ATPID_SLURMD_PORT:-6818}
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
# accounting off, as on most small clusters: sacct answers nothing, squeue does
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
# a quick cluster: killed steps go within seconds, finished jobs leave squeue at once
KillWait=5
MinJobAge=2
InactiveLimit=0
SlurmdTimeout=60
$node State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
  munged --socket="$dir/munge/munge.socket" --pid-file="$dir/munged.pid" --log-file="$dir/log/munged.log" \
    --seed-file="$dir/munge/seed" --force 2>"$dir/log/munged.err" \
    || die "munged did not start: $(tail -1 "$dir/log/munged.err")"
  export SLURM_CONF="$dir/slurm.conf"
  slurmctld -i 2>"$dir/log/slurmctld.err" || die "slurmctld did not start: $(tail -1 "$dir/log/slurmctld.err")"
  slurmd 2>"$dir/log/slurmd.err" || die "slurmd did not start: $(tail -1 "$dir/log/slurmd.err")"
  for _ in $(seq 60); do
    state=$(sinfo -h -N -o %T 2>/dev/null | head -1 || true)
    [ "$state" = idle ] && { say "node $host idle ($(echo "$node" | cut -d' ' -f2-)); SLURM_CONF=$SLURM_CONF"; return; }
    sleep 0.5
  done
  tail -5 "$dir/log/slurmctld.log" "$dir/log/slurmd.log" >&2 || true
  stop >/dev/null
  die "the node did not come up idle within 30 s (state: ${state:-none}); logs in $dir/log"
}

case "$action" in
  start) start ;;
  stop) stop ;;
  *) die "usage: cluster.sh start|stop DIR" ;;
esac
