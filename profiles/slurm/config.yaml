# Snakemake profile for a SLURM cluster (executor plugin snakemake-executor-plugin-slurm,
# pip install -e ".[cluster]"). Run from the login node, in the repository (or pass --directory):
#
#   snakemake --profile profiles/slurm
#   snakemake --profile profiles/slurm --config valve=cases/my_valve.toml
#
# Every rule declares threads, mem_mb and runtime (minutes) in the workflow rules (workflow/rules/*.smk); the plugin turns
# them into sbatch --cpus-per-task, --mem and --time. Override one rule here or on the command line:
#   set-resources: {solve: {runtime: 120}}   or   --set-resources solve:runtime=120
# SLURM logs: .snakemake/slurm_logs/<rule>/<wildcards>/<slurm job id>.log (kept for failed jobs);
# the rules' own logs and benchmarks: results/<valve>/.../logs, .../benchmarks as in a local run.

executor: slurm
# resources of jobs whose rule does not declare them, and the SLURM-only ones of every job
default-resources:
  # partition (queue) to submit to: replace the placeholder with one of `sinfo -s`
  slurm_partition: "CHANGE_ME"
  # account to charge, if your site needs one (sacctmgr show assoc user=$USER); else leave it out
  # slurm_account: "my_project"
  mem_mb: 1000
  runtime: 10
# at most this many jobs queued or running at once (one sweep has strokes x pressure drops solves)
jobs: 50
# seconds to wait for the output files of a finished job to appear on the shared file system
latency-wait: 60
# a failed job (node failure, time limit) is resubmitted this many times before the workflow stops
retries: 2
# jobs that do not depend on a failed one keep running
keep-going: true
# jobs killed mid-run (e.g. the workflow was interrupted) are rerun
rerun-incomplete: true
# the OpenFOAM environment, valvelut and snakemake must be on PATH in the jobs: SLURM passes the
# submitting shell's environment to the job by default, so `source scripts/setup.sh` before running.
