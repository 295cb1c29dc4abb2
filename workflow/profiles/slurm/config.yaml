# Snakemake profile for a SLURM cluster (snakemake-executor-plugin-slurm). Use:
#   snakemake --profile workflow/profiles/slurm
# Every job is one sbatch job; the parallel unit of training is the shard (train_shard, one
# job per fhmm.shard_size visual classes). Set your partition / account here or per rule.
executor: slurm
jobs: 100                     # jobs queued at once
latency-wait: 60              # seconds to wait for output files on a shared file system
retries: 1
rerun-incomplete: true
printshellcmds: true
default-resources:
  slurm_partition: "main"     # your cluster's partition
  # slurm_account: "my_account"
  runtime: 30                 # minutes
  mem_mb: 2000
  cpus_per_task: 1
set-resources:
  demo_corpus: {runtime: 60, cpus_per_task: 2}
  train_shard: {runtime: 120, mem_mb: 3000}
  baselines: {runtime: 60, mem_mb: 8000}
  synthesize: {runtime: 60, mem_mb: 3000}
