#!/usr/bin/env bash
# A local stand-in for a batch scheduler, for the test of the cluster-generic executor.
#   local_scheduler.sh submit DIR RULE MEM_MB RUNTIME JOBSCRIPT  -> prints a job id
#   local_scheduler.sh status DIR JOBID                          -> running / success / failed
# A submitted job runs detached in its own process, as a scheduler would start it; its
# resources are recorded in DIR/submitted.tsv. The first submission of the rule named in
# DIR/fail_once fails without running, so that Snakemake's retry is exercised.
set -euo pipefail
cmd=$1 dir=$2
mkdir -p "$dir"
if [ "$cmd" = submit ]; then
  rule=$3 mem=$4 runtime=$5 jobscript=$6
  id="$(date +%s%N)$$"
  printf '%s\t%s\t%s\t%s\n' "$id" "$rule" "$mem" "$runtime" >> "$dir/submitted.tsv"
  if [ -f "$dir/fail_once" ] && [ "$(cat "$dir/fail_once")" = "$rule" ]; then
    rm "$dir/fail_once"
    echo 1 > "$dir/$id.exit"
  else
    nohup bash -c "bash '$jobscript' > '$dir/$id.log' 2>&1; echo \$? > '$dir/$id.exit'" \
      > /dev/null 2>&1 &
  fi
  echo "$id"
else
  id=$3
  if [ ! -f "$dir/$id.exit" ]; then echo running
  elif [ "$(cat "$dir/$id.exit")" = 0 ]; then echo success
  else echo failed
  fi
fi
