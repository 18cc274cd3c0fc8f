# Snakemake profile: the workflow through a batch scheduler emulated on this machine
# (executor cluster-generic with scripts/local_submit.sh, local_status.sh, local_cancel.sh).
# It exercises the same path as a real cluster: every job is written as a job script, submitted,
# run detached in its own process, and polled for its status; tests/pipeline/test_workflow.py runs it.
#
#   snakemake --profile profiles/local-cluster
#   valvelut run -- --profile profiles/local-cluster
#
# Paths of the scripts are relative to this profile folder (Snakemake resolves a value that names
# an existing file there). Job records and logs: .snakemake/local-cluster/<job id>/ in the working
# directory (or $VALVELUT_QUEUE), the rules' own logs as always under results/<valve>/.

executor: cluster-generic
# called as: local_submit.sh JOBSCRIPT, prints the job id
cluster-generic-submit-cmd: ../../scripts/local_submit.sh
# called as: local_status.sh JOBID, prints running | success | failed (from the recorded exit code)
cluster-generic-status-cmd: ../../scripts/local_status.sh
# called with the job ids of the running jobs when snakemake is interrupted
cluster-generic-cancel-cmd: ../../scripts/local_cancel.sh
# at most this many jobs queued or running at once: one, since this 2-core machine runs at most one
# OpenFOAM case at a time (raise it on a bigger machine)
jobs: 1
# a local queue is cheap to ask: poll every second (Snakemake's default is 10 s)
seconds-between-status-checks: 1
# seconds to wait for the output files of a finished job to appear (shared file systems lag)
latency-wait: 5
# a failed job is submitted once more before the workflow stops
retries: 1
# a failed job does not stop the jobs that do not depend on it
keep-going: true
# jobs killed mid-run (e.g. the workflow was interrupted) are rerun, not complained about
rerun-incomplete: true
