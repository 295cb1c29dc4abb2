# Snakemake profile for any batch system through snakemake-executor-plugin-cluster-generic:
# each job is submitted with the command below (here PBS / Torque's qsub; write your own),
# with the memory (mem_mb), time limit (runtime, minutes) and CPUs (threads) its rule
# declares. Use:
#   snakemake --profile workflow/profiles/cluster-generic
executor: cluster-generic
cluster-generic-submit-cmd: >-
  mkdir -p logs/cluster &&
  qsub -V -d . -N {rule} -l nodes=1:ppn={threads},mem={resources.mem_mb}mb,walltime={resources.runtime}:00
  -o logs/cluster/ -e logs/cluster/
jobs: 50
latency-wait: 60
retries: 1
rerun-incomplete: true
