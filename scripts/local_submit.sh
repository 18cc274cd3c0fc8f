#!/usr/bin/env bash
# A batch scheduler emulated on this machine, for the local-cluster profile (Snakemake executor
# cluster-generic; see profiles/local-cluster/config.yaml). Snakemake calls
#
#   local_submit.sh JOBSCRIPT          -> prints the job id (one line), returns at once
#   local_status.sh JOBID              -> prints running | success | failed
#   local_cancel.sh JOBID ...          -> stops the jobs (Ctrl-C of snakemake)
#
# as it calls sbatch/squeue/scancel on a real cluster. The job runs detached (setsid + nohup, its
# own session and process group), so it survives the submitting shell like a batch job. One folder
# per job in the queue folder $VALVELUT_QUEUE (default .snakemake/local-cluster in the snakemake
# working directory):
#   <id>/jobscript.sh   copy of the job script Snakemake wrote
#   <id>/properties.json  the job's properties (rule, wildcards, threads, resources) from its header
#   <id>/pid            process (group) id of the running job
#   <id>/log            stdout and stderr of the job (what slurm-<id>.out would be)
#   <id>/exit           exit code, written when the job ends (its absence = still running or killed)
set -euo pipefail
if [ $# -ne 1 ] || [ ! -f "$1" ]; then
  echo "local_submit.sh: usage: local_submit.sh JOBSCRIPT (got: $*)" >&2
  exit 2
fi
queue="${VALVELUT_QUEUE:-.snakemake/local-cluster}"
mkdir -p "$queue"
queue="$(cd "$queue" && pwd)"

# next job id: a counter under a lock, as a scheduler hands them out
exec 9>"$queue/.lock"
flock 9
id=$(( $(cat "$queue/last_id" 2>/dev/null || echo 0) + 1 ))
echo "$id" > "$queue/last_id"
exec 9>&-

job="$queue/$id"
mkdir -p "$job"
cp "$1" "$job/jobscript.sh"
sed -n 's/^# properties = //p' "$job/jobscript.sh" > "$job/properties.json"

# detached: new session (the job shell is its leader and records its pid), no terminal, no pipe
# back to snakemake (else snakemake would wait for the job to end)
setsid nohup /bin/sh -c 'echo $$ > "$1/pid"; /bin/sh "$1/jobscript.sh" > "$1/log" 2>&1
                         echo $? > "$1/exit.tmp"; mv "$1/exit.tmp" "$1/exit"' \
  local-job "$job" < /dev/null > /dev/null 2>&1 &
for _ in $(seq 100); do [ -s "$job/pid" ] && break; sleep 0.1; done
if [ ! -s "$job/pid" ]; then
  echo "local_submit.sh: job $id did not start within 10 s" >&2
  exit 1
fi
echo "$id"
