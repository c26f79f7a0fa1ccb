#!/usr/bin/env bash
# A one-node Slurm cluster in a folder, for trying the scripts and for the tests:
#
#   scripts/slurm/local-cluster.sh start DIR [PORT]   # prints `export SLURM_CONF=DIR/slurm.conf`
#   scripts/slurm/local-cluster.sh stop DIR
#
# Everything lives in DIR: its own slurm.conf, state, spool, logs and munge key and socket; the
# daemons (munged, slurmctld, slurmd; Debian's slurm-wlm and munge, scripts/slurm/install.sh)
# listen on 127.0.0.1, slurmctld on PORT (default 16817) and slurmd on PORT + 1. The node is
# this machine with its CPUs. `stop` ends the three daemons by the ids in their pid files.
set -euo pipefail
cmd=${1:?usage: local-cluster.sh start|stop DIR [PORT]}
d=${2:?usage: local-cluster.sh start|stop DIR [PORT]}
port=${3:-16817}
if [ "$cmd" = stop ]; then
  for pid in "$d/slurmd.pid" "$d/slurmctld.pid" "$d/munge/munged.pid"; do
    if [ -s "$pid" ]; then kill "$(cat "$pid")" 2>/dev/null || true; fi
  done
  exit 0
fi
[ "$cmd" = start ] || { echo "local-cluster.sh: the command is start or stop, not '$cmd'" >&2; exit 2; }
for tool in munged mungekey slurmctld slurmd sbatch sinfo; do
  command -v "$tool" >/dev/null || { echo "local-cluster.sh: $tool is not installed: run scripts/slurm/install.sh" >&2; exit 1; }
done
mkdir -p "$d/state" "$d/spool" "$d/munge"
d=$(cd "$d" && pwd)
chmod 700 "$d/munge"
host=$(hostname -s)
cpus=$(nproc)
mungekey --create --keyfile="$d/munge/munge.key" --force
chmod 600 "$d/munge/munge.key"
munged --key-file="$d/munge/munge.key" --socket="$d/munge/munge.socket" \
  --pid-file="$d/munge/munged.pid" --log-file="$d/munge/munged.log" \
  --seed-file="$d/munge/munged.seed" --force
cat > "$d/slurm.conf" <<CONF
ClusterName=gamap-local
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$d/munge/munge.socket
SlurmUser=$(id -un)
StateSaveLocation=$d/state
SlurmdSpoolDir=$d/spool
SlurmctldPidFile=$d/slurmctld.pid
SlurmdPidFile=$d/slurmd.pid
SlurmctldLogFile=$d/slurmctld.log
SlurmdLogFile=$d/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
ReturnToService=2
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$d/slurm.conf"
slurmctld -f "$SLURM_CONF"
slurmd -f "$SLURM_CONF"
# Up when the node reports idle (a few seconds).
for _ in $(seq 1 60); do
  if sinfo -h -o '%t' 2>/dev/null | grep -qx idle; then
    echo "export SLURM_CONF=$SLURM_CONF"
    exit 0
  fi
  sleep 0.5
done
echo "local-cluster.sh: the node did not come up; see $d/slurmctld.log and $d/slurmd.log" >&2
exit 1
