#!/usr/bin/env bash
# A one-node Slurm cluster on this Debian machine, for the test suite's Slurm run:
#   sudo bash tests/slurm/up.sh      # idempotent: a cluster already up is left as it is
#   sudo bash tests/slurm/down.sh    # stops the daemons it started
# Installs Debian's slurm-wlm and munge, writes a munge key and /etc/slurm/slurm.conf from the
# machine's CPUs and memory (partition "main", no accounting database: job states come from
# squeue, finished jobs stay visible to scontrol for an hour), starts munged, slurmctld and
# slurmd, and waits until the node is idle. Exits 77 with the reason where it cannot run
# (not root, no apt-get), which the tests read as "skip".
set -euo pipefail

STATE=/run/avmap-slurm            # pid files of the daemons this script started
CONF=/etc/slurm/slurm.conf

skip() { echo "slurm cluster not started: $*" >&2; exit 77; }

node_idle() {
    command -v sinfo >/dev/null && timeout 10 sinfo -h -N -o "%T" 2>/dev/null | grep -qx "idle"
}

[ "$(id -u)" = 0 ] || skip "needs root (daemons, /etc/slurm)"
command -v apt-get >/dev/null || skip "no apt-get (not a Debian machine)"
if node_idle; then
    echo "slurm cluster already up: $(sinfo -h -o '%P %D %c %m %T' | head -1)"
    exit 0
fi

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    echo "installing slurm-wlm and munge (Debian packages)"
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
        slurm-wlm munge) >/dev/null 2>&1 || skip "apt-get could not install slurm-wlm munge"
fi

mkdir -p "$STATE" /etc/munge /run/munge /var/lib/munge /var/log/munge \
    /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
if [ ! -s /etc/munge/munge.key ]; then
    dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
fi
chown -R munge:munge /etc/munge /run/munge /var/lib/munge /var/log/munge
chmod 0700 /etc/munge /var/lib/munge /var/log/munge
chmod 0755 /run/munge
chmod 0400 /etc/munge/munge.key

host=$(hostname -s)
cpus=$(nproc)
mem_mb=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 1024 ))  # 1 GB for the OS
cat > "$CONF" <<EOF
# Written by avmap's tests/slurm/up.sh: one node, the machine's CPUs and memory.
ClusterName=avmap
SlurmctldHost=$host
SlurmUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
SchedulerType=sched/backfill
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=$STATE/slurmctld.pid
SlurmdPidFile=$STATE/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
MpiDefault=none
ReturnToService=2
MinJobAge=3600
KillWait=5
OverTimeLimit=0
InactiveLimit=0
NodeName=$host CPUs=$cpus RealMemory=$mem_mb State=UNKNOWN
PartitionName=main Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF

if ! pgrep -x munged >/dev/null; then
    runuser -u munge -- /usr/sbin/munged --pid-file=/run/munge/munged.pid
    cp /run/munge/munged.pid "$STATE/munged.pid"
fi
pgrep -x slurmctld >/dev/null || /usr/sbin/slurmctld
pgrep -x slurmd >/dev/null || /usr/sbin/slurmd

for _ in $(seq 1 60); do
    if node_idle; then
        echo "slurm cluster up: $(sinfo -h -o '%P %D nodes, %c CPUs, %m MB, %T' | head -1)" \
             "($(sinfo --version))"
        exit 0
    fi
    scontrol update nodename="$host" state=resume >/dev/null 2>&1 || true
    sleep 1
done
echo "slurm daemons started but the node is not idle:" >&2
sinfo -N -l >&2 || true
tail -5 /var/log/slurm/slurmctld.log /var/log/slurm/slurmd.log >&2 || true
exit 1
