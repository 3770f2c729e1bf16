#!/usr/bin/env bash
# A real single-node Slurm cluster on this machine, for tests/slurm.rs and for trying
# `serl-bench sweep SPEC --slurm` by hand: installs Debian's slurm-wlm and munge if missing,
# writes /etc/slurm/slurm.conf (this host as the one node, all its cores, one partition `debug`,
# no accounting database), starts munged, slurmctld and slurmd, and waits until the node is idle.
#
#   sudo tools/slurm-local.sh          # start (idempotent: a running cluster is left as it is)
#   tools/slurm-local.sh stop          # stop the daemons
#
# It prints `slurm-local: ready (...)` on success; on failure it prints why, with the daemons'
# logs, and exits non-zero (the Slurm test then fails and says so: it never passes silently).
set -euo pipefail

log() { echo "slurm-local: $*" >&2; }
fail() {
  log "FAILED: $*"
  for f in /var/log/slurm/slurmctld.log /var/log/slurm/slurmd.log /var/log/munge/munged.log; do
    [ -f "$f" ] && { echo "--- $f (last 20 lines)" >&2; tail -20 "$f" >&2; }
  done
  exit 1
}

if [ "${1:-start}" = stop ]; then
  pkill -x slurmd || true
  pkill -x slurmctld || true
  pkill -x munged || true
  log "stopped"
  exit 0
fi

if [ "$(id -u)" -ne 0 ]; then
  fail "must run as root (it installs packages and starts system daemons)"
fi
# One start at a time (two test processes may call it at once). The daemons are started with the
# lock's descriptor closed (9>&-): one that kept it would hold the lock for its lifetime and make
# every later call wait forever.
exec 9>/run/serl-slurm-local.lock
flock 9

if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null || ! command -v munged >/dev/null; then
  log "installing slurm-wlm and munge from Debian"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -q >/dev/null || fail "apt-get update"
  apt-get install -y -q --no-install-recommends slurm-wlm munge >/dev/null || fail "apt-get install slurm-wlm munge"
fi

host=$(hostname -s)
cpus=$(nproc)
mem=$(awk '/MemTotal/ { printf "%d", $2 / 1024 * 0.9 }' /proc/meminfo)

# munge: the key Debian's package made (or a new one), owned by the munge user.
mkdir -p /etc/munge /var/log/munge /run/munge /var/lib/munge
[ -s /etc/munge/munge.key ] || dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
chown -R munge:munge /etc/munge /var/log/munge /run/munge /var/lib/munge
chmod 0700 /etc/munge /var/log/munge /var/lib/munge
chmod 0755 /run/munge
chmod 0400 /etc/munge/munge.key
if ! pgrep -x munged >/dev/null; then
  runuser -u munge -- /usr/sbin/munged 9>&- || fail "munged did not start"
fi
for _ in $(seq 50); do munge -n >/dev/null 2>&1 && break; sleep 0.1; done
munge -n | unmunge >/dev/null 2>&1 || fail "munge does not round-trip a credential"

mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm /run/slurm
conf=/etc/slurm/slurm.conf
cat > "$conf.new" <<EOF
# Written by serl-bench tools/slurm-local.sh: a single-node cluster on $host.
ClusterName=serl-local
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
ReturnToService=2
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurm/slurmctld.pid
SlurmdPidFile=/run/slurm/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
SlurmctldTimeout=30
SlurmdTimeout=60
InactiveLimit=0
KillWait=5
MinJobAge=600
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
if ! cmp -s "$conf.new" "$conf"; then
  mv "$conf.new" "$conf"
  pkill -x slurmd || true
  pkill -x slurmctld || true
  sleep 1
else
  rm -f "$conf.new"
fi
# Debian's daemons read /etc/slurm/slurm.conf; cgroup.conf is not needed with proctrack/linuxproc.

if ! pgrep -x slurmctld >/dev/null; then
  slurmctld -c 9>&- || fail "slurmctld did not start"
fi
for _ in $(seq 100); do scontrol ping 2>/dev/null | grep -q UP && break; sleep 0.2; done
scontrol ping | grep -q UP || fail "slurmctld does not answer scontrol ping"
if ! pgrep -x slurmd >/dev/null; then
  slurmd 9>&- || fail "slurmd did not start"
fi
for _ in $(seq 150); do
  state=$(sinfo -h -n "$host" -o %T 2>/dev/null | head -1)
  case "$state" in idle*|mixed*|allocated*) break ;; esac
  sleep 0.2
done
case "${state:-}" in
  idle*|mixed*|allocated*) ;;
  *) scontrol update nodename="$host" state=resume 2>/dev/null || true; sleep 2
     state=$(sinfo -h -n "$host" -o %T | head -1)
     case "$state" in idle*|mixed*|allocated*) ;; *) fail "node $host is '$state', not idle" ;; esac ;;
esac
log "ready (node $host, $cpus CPUs, partition debug, state $state)"
