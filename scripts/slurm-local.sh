#!/usr/bin/env bash
# A private single-node Slurm cluster on localhost, for the sweep tests (issue 16) and for
# trying `sandservo sweep slurm` on one machine:
#
#   scripts/slurm-local.sh start DIR   # munged, slurmctld and slurmd, all state under DIR
#   source DIR/env.sh                  # SLURM_CONF (and the munge socket) for sbatch/squeue
#   scripts/slurm-local.sh stop DIR
#
# Needs Debian's slurm-wlm and munge (scripts/setup.sh installs them) and root: slurmd
# starts jobs as their user. Everything (key, sockets, ports, logs, spool) is private to
# DIR, so it neither needs nor touches /etc/slurm or a system munged, and two clusters can
# run side by side (the ports are chosen free at start).
set -euo pipefail

usage() { echo "usage: $0 start|stop DIR" >&2; exit 2; }
[ $# -eq 2 ] || usage
action=$1
dir=$(mkdir -p "$2" && cd "$2" && pwd)
case "$dir" in
  *[[:space:]]* | *%* | *'$'* | *'`'* | *'"'* | *"'"*)
    echo "slurm-local: $dir: slurm.conf paths cannot hold spaces, quotes, \$, \` or %" >&2
    exit 2 ;;
esac

stop() {
  for daemon in slurmd slurmctld munged; do
    pidfile="$dir/$daemon.pid"
    if [ -f "$pidfile" ]; then
      pid=$(cat "$pidfile")
      # Only the daemon this cluster started (a stale pid file may name another process).
      if [ "$(cat "/proc/$pid/comm" 2>/dev/null)" = "$daemon" ]; then
        kill "$pid" 2>/dev/null || true
        for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
        kill -9 "$pid" 2>/dev/null || true
      fi
      rm -f "$pidfile"
    fi
  done
}

# Two distinct free ports on loopback, held together while chosen.
free_ports() {
  python3 - <<'EOF'
import socket
a, b = socket.socket(), socket.socket()
a.bind(("127.0.0.1", 0))
b.bind(("127.0.0.1", 0))
print(a.getsockname()[1], b.getsockname()[1])
EOF
}

wait_for() { # what, seconds, command...
  local what=$1 secs=$2; shift 2
  for _ in $(seq $((secs * 10))); do
    if "$@" >/dev/null 2>&1; then return 0; fi
    sleep 0.1
  done
  echo "slurm-local: $what did not come up in $secs s; logs in $dir" >&2
  tail -n 20 "$dir"/*.log >&2 || true
  stop
  exit 1
}

case "$action" in
  stop) stop; exit 0 ;;
  start) ;;
  *) usage ;;
esac

if [ "$(id -u)" -ne 0 ]; then
  echo "slurm-local: needs root (slurmd runs jobs as their user)" >&2
  exit 1
fi
for tool in munged mungekey slurmctld slurmd sbatch squeue scontrol; do
  command -v "$tool" >/dev/null 2>&1 || { echo "slurm-local: $tool not found (apt-get install slurm-wlm munge)" >&2; exit 1; }
done
stop
# Whatever fails from here stops what has started.
trap 'echo "slurm-local: start failed; stopping what started (logs in $dir)" >&2; stop' ERR
mkdir -p "$dir/spool/ctld" "$dir/spool/d" "$dir/munge"
chmod 700 "$dir/munge"

# Munge: a fresh key, a private socket.
rm -f "$dir/munge/munge.key"
mungekey --create --keyfile="$dir/munge/munge.key" >/dev/null
chmod 400 "$dir/munge/munge.key"
socket="$dir/munge/munge.socket"
munged --force --key-file="$dir/munge/munge.key" --socket="$socket" \
  --pid-file="$dir/munged.pid" --log-file="$dir/munged.log" --seed-file="$dir/munge/seed"
wait_for munged 10 test -S "$socket"

# The node as slurmd sees it (CPUs, memory), one partition, no accounting database: job
# states come from squeue/scontrol, which keep finished jobs for MinJobAge seconds.
node_line=$(slurmd -C | head -n 1 | sed -E 's/^NodeName=[^ ]+ //')
read -r ctld_port d_port < <(free_ports)
cat >"$dir/slurm.conf" <<EOF
ClusterName=sandservo-local
SlurmctldHost=localhost(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$d_port
AuthType=auth/munge
AuthInfo=socket=$socket
CredType=cred/munge
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$dir/spool/ctld
SlurmdSpoolDir=$dir/spool/d
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
SchedulerType=sched/backfill
SchedulerParameters=sched_interval=1
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
MpiDefault=none
ReturnToService=2
MinJobAge=600
KillWait=10
SlurmdTimeout=60
InactiveLimit=0
MaxArraySize=10001
NodeName=sandservo-local NodeAddr=127.0.0.1 $node_line State=UNKNOWN
PartitionName=local Nodes=sandservo-local Default=YES MaxTime=INFINITE State=UP
EOF

printf 'export SLURM_CONF=%q\n' "$dir/slurm.conf" >"$dir/env.sh"
export SLURM_CONF="$dir/slurm.conf"
slurmctld -f "$SLURM_CONF"
wait_for slurmctld 20 scontrol ping
slurmd -f "$SLURM_CONF" -N sandservo-local
wait_for "node sandservo-local" 30 bash -c 'sinfo -h -N -o %T | grep -qE "^(idle|mixed|allocated)"'
trap - ERR
echo "slurm-local: up in $dir (source $dir/env.sh)"
