#!/usr/bin/env bash
# A real single-node Slurm cluster on localhost, for the batch tests and for trying
# `ras batch submit --slurm` without a cluster: munged + slurmctld + slurmd from Debian's
# slurm-wlm packages (scripts/setup installs them), all state under one folder.
#
#   scripts/slurm-local.sh start DIR   start (or reuse) the cluster; prints `export SLURM_CONF=...`
#   scripts/slurm-local.sh stop DIR    stop the daemons this script started in DIR, remove DIR
#
# No systemd, no cgroups: ProctrackType=proctrack/linuxproc, TaskPlugin=task/none,
# SelectType=select/cons_tres; no accounting database (so sacct reports accounting disabled).
# munge gets its own key and socket in DIR, so nothing of a host's own munge/Slurm is touched.
# The daemons run as the calling user, which must be root (slurmd starts jobs as their user).
set -euo pipefail
cmd="${1:-}"; dir="${2:-}"
if [ -z "$cmd" ] || [ -z "$dir" ]; then
  echo "usage: $0 start|stop DIR" >&2; exit 64
fi

stop() {
  for p in slurmd slurmctld munged; do
    if [ -f "$dir/$p.pid" ]; then
      pid="$(cat "$dir/$p.pid" 2>/dev/null || true)"
      if [ -n "$pid" ] && kill -0 "$pid" 2>/dev/null; then
        kill "$pid" 2>/dev/null || true
        for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
        kill -9 "$pid" 2>/dev/null || true
      fi
    fi
  done
}

case "$cmd" in
stop)
  stop
  rm -rf "$dir"
  exit 0 ;;
start) ;;
*) echo "usage: $0 start|stop DIR" >&2; exit 64 ;;
esac

for b in munged slurmctld slurmd sbatch sinfo; do
  command -v "$b" >/dev/null 2>&1 || PATH="$PATH:/usr/sbin:/sbin"
  command -v "$b" >/dev/null 2>&1 || { echo "slurm-local: $b not found (run scripts/setup)" >&2; exit 69; }
done
if [ "$(id -u)" != 0 ]; then
  echo "slurm-local: needs root (slurmd runs jobs as their submitting user)" >&2; exit 77
fi

mkdir -p "$dir"
dir="$(cd "$dir" && pwd)"
conf="$dir/slurm.conf"
export SLURM_CONF="$conf"
if [ -f "$dir/slurmctld.pid" ] && kill -0 "$(cat "$dir/slurmctld.pid")" 2>/dev/null; then
  echo "export SLURM_CONF=$conf"; exit 0
fi
mkdir -p "$dir/munge" "$dir/ctld" "$dir/spool"
chmod 700 "$dir/munge"

# munge: own key, socket and seed in DIR.
key="$dir/munge/munge.key"
[ -f "$key" ] || { head -c 1024 /dev/urandom > "$key"; chmod 400 "$key"; }
sock="$dir/munge/munge.socket"
munged --force --key-file="$key" --socket="$sock" --pid-file="$dir/munged.pid" \
  --log-file="$dir/munged.log" --seed-file="$dir/munge/seed" 2>>"$dir/munged.err"

free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }
ctld_port="$(free_port)"; d_port="$(free_port)"
while [ "$d_port" = "$ctld_port" ]; do d_port="$(free_port)"; done

# What slurmd sees of this machine (CPUs, sockets, cores), with memory left for the system.
hw="$(slurmd -C 2>/dev/null | head -n1)"
node="$(hostname -s)"
cpus="$(sed -n 's/.*CPUs=\([0-9]*\).*/\1/p' <<<"$hw")"; cpus="${cpus:-$(nproc)}"
mem_mb=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 / 2 ))
topo="$(grep -o 'Boards=[0-9]* SocketsPerBoard=[0-9]* CoresPerSocket=[0-9]* ThreadsPerCore=[0-9]*' <<<"$hw" || true)"

cat > "$conf" <<EOF
ClusterName=raslocal
SlurmctldHost=$node(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$d_port
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$sock
StateSaveLocation=$dir/ctld
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
ReturnToService=2
SchedulerType=sched/backfill
SlurmctldTimeout=30
SlurmdTimeout=30
InactiveLimit=0
KillWait=5
MinJobAge=300
DefMemPerCPU=1024
NodeName=$node NodeAddr=127.0.0.1 CPUs=$cpus $topo RealMemory=$mem_mb State=UNKNOWN
PartitionName=debug Nodes=$node Default=YES MaxTime=INFINITE State=UP
EOF

slurmctld -f "$conf" -i 2>>"$dir/slurmctld.err"
slurmd -f "$conf" 2>>"$dir/slurmd.err"
for _ in $(seq 100); do
  state="$(sinfo -h -N -o %T 2>/dev/null | head -n1 || true)"
  case "$state" in idle*|mixed*|allocated*) echo "export SLURM_CONF=$conf"; exit 0 ;; esac
  sleep 0.2
done
echo "slurm-local: the node did not come up (state: ${state:-none}); logs in $dir:" >&2
tail -n 20 "$dir"/*.log "$dir"/*.err >&2 2>/dev/null || true
exit 1
