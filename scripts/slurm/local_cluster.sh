#!/usr/bin/env bash
# A private one-node Slurm cluster (munge + slurmctld + slurmd, as root) in a folder, for
# testing scripts/slurm/sharded_pipeline.sh on one machine:
#   scripts/slurm/local_cluster.sh start DIR   # prints the SLURM_CONF to export
#   scripts/slurm/local_cluster.sh stop DIR
# Needs the Debian packages slurm-wlm and munge. Nothing outside DIR is configured: the
# system's munge and slurm services are not used.
set -euo pipefail
cmd="${1:?start|stop}"; DIR="$(mkdir -p "${2:?folder}" && cd "$2" && pwd)"
case "$cmd" in
  stop)
    for p in slurmd slurmctld munged; do
      [ -f "$DIR/$p.pid" ] && kill "$(cat "$DIR/$p.pid")" 2>/dev/null || true
    done
    sleep 1
    exit 0 ;;
  start) ;;
  *) echo "usage: $0 start|stop DIR" >&2; exit 2 ;;
esac
[ "$(id -u)" = 0 ] || { echo "local_cluster.sh: needs root (slurmd runs jobs as their user)" >&2; exit 1; }
for b in munged slurmctld slurmd sbatch; do
  command -v "$b" > /dev/null || { echo "local_cluster.sh: $b not found (apt-get install slurm-wlm munge)" >&2; exit 1; }
done
HOST=$(hostname -s)
# Free ports, so a system Slurm (or a second test) is not disturbed: nothing answers there.
free_port() {
  local p
  while :; do
    p=$((20000 + RANDOM % 40000))
    (exec 3<> "/dev/tcp/127.0.0.1/$p") 2> /dev/null || { echo "$p"; return; }
  done
}
PCTL=$(free_port); PD=$(free_port)
while [ "$PD" = "$PCTL" ]; do PD=$(free_port); done
mkdir -p "$DIR/state" "$DIR/spool" "$DIR/munge"
chmod 700 "$DIR/munge"
[ -f "$DIR/munge/munge.key" ] || { dd if=/dev/urandom bs=1 count=1024 of="$DIR/munge/munge.key" 2>/dev/null; chmod 400 "$DIR/munge/munge.key"; }
munged --force --key-file "$DIR/munge/munge.key" --socket "$DIR/munge/munge.socket" \
  --pid-file "$DIR/munged.pid" --log-file "$DIR/munged.log" --seed-file "$DIR/munge/seed"
CPUS=$(nproc)
MEM=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 / 2 ))
cat > "$DIR/slurm.conf" <<CONF
ClusterName=hddnet-test
SlurmctldHost=$HOST(127.0.0.1)
SlurmUser=root
AuthType=auth/munge
AuthInfo=socket=$DIR/munge/munge.socket
CredType=cred/munge
SlurmctldPort=$PCTL
SlurmdPort=$PD
StateSaveLocation=$DIR/state
SlurmdSpoolDir=$DIR/spool
SlurmctldPidFile=$DIR/slurmctld.pid
SlurmdPidFile=$DIR/slurmd.pid
SlurmctldLogFile=$DIR/slurmctld.log
SlurmdLogFile=$DIR/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SchedulerType=sched/builtin
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
JobAcctGatherType=jobacct_gather/none
NodeName=$HOST NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=$MEM State=UNKNOWN
PartitionName=test Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$DIR/slurm.conf"
slurmctld -c
slurmd -c
for _ in $(seq 60); do
  if sinfo -h -o %T 2>/dev/null | grep -Eq '^(idle|mixed|allocated)'; then
    # Up is not enough: the node must also run a job (slurmstepd, credentials).
    if timeout 60 sbatch --wait -o "$DIR/probe.log" --wrap true > /dev/null 2>&1; then
      echo "SLURM_CONF=$SLURM_CONF"; exit 0
    fi
    echo "local_cluster.sh: the node is up but did not run a trivial job; logs in $DIR" >&2
    tail -5 "$DIR/slurmctld.log" "$DIR/slurmd.log" >&2 || true
    exit 1
  fi
  sleep 1
done
echo "local_cluster.sh: the node did not come up; logs in $DIR" >&2
tail -5 "$DIR/slurmctld.log" "$DIR/slurmd.log" >&2 || true
exit 1
