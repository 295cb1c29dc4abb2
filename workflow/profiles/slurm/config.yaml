# Snakemake profile for a Slurm cluster (snakemake-executor-plugin-slurm). Use:
#   snakemake --profile workflow/profiles/slurm [--default-resources slurm_partition=P]
#             [--slurm-no-account | --default-resources slurm_account=A]
# Every rule job is one sbatch job, with the memory (mem_mb), time limit (runtime, minutes)
# and CPUs (threads) the rule declares; small aggregation rules run on the submitting host
# (localrules). This file holds only site settings: give your partition and account on the
# command line, as above, or here.
executor: slurm
jobs: 100                     # jobs queued at once
latency-wait: 60              # seconds to wait for output files on a shared file system
retries: 1                    # a failed job (a node lost, a time limit hit) is submitted once more
rerun-incomplete: true
printshellcmds: true
# default-resources:
#   slurm_partition: "my_partition"
#   slurm_account: "my_account"
