#!/usr/bin/env bash
# Stop the daemons tests/slurm/up.sh started, by the process ids it recorded.
set -uo pipefail
STATE=/run/avmap-slurm
[ -d "$STATE" ] || { echo "no slurm cluster of tests/slurm/up.sh here"; exit 0; }
for daemon in slurmd slurmctld munged; do
    pidfile="$STATE/$daemon.pid"
    [ -s "$pidfile" ] || continue
    pid=$(cat "$pidfile")
    if kill "$pid" 2>/dev/null; then
        for _ in $(seq 1 20); do kill -0 "$pid" 2>/dev/null || break; sleep 0.5; done
        echo "stopped $daemon ($pid)"
    fi
    rm -f "$pidfile"
done
