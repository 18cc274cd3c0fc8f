#!/usr/bin/env bash
# Cancel jobs of the emulated scheduler (scripts/local_submit.sh): SIGTERM to each job's process
# group (the job is a session leader, so this reaches the snakemake job and OpenFOAM under it).
set -uo pipefail
queue="${VALVELUT_QUEUE:-.snakemake/local-cluster}"
for id in "$@"; do
  pid="$(cat "$queue/$id/pid" 2>/dev/null)" || continue
  kill -TERM -- "-$pid" 2>/dev/null || true
done
