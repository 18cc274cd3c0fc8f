#!/usr/bin/env bash
# Status of a job of the emulated scheduler (scripts/local_submit.sh, which describes the job
# records): prints one line, running | success | failed, from the recorded exit code.
set -euo pipefail
queue="${VALVELUT_QUEUE:-.snakemake/local-cluster}"
job="$queue/${1:?local_status.sh: usage: local_status.sh JOBID}"

from_exit() { if [ "$(cat "$job/exit")" = 0 ]; then echo success; else echo failed; fi; }

if [ -f "$job/exit" ]; then
  from_exit
elif [ -f "$job/pid" ] && kill -0 "$(cat "$job/pid")" 2>/dev/null; then
  echo running
elif [ -f "$job/exit" ]; then  # it ended between the two checks
  from_exit
else  # unknown job, or killed before it could record an exit code
  echo failed
fi
