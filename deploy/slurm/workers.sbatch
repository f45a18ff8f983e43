#!/usr/bin/env bash
# coevo workers as a SLURM job array: one worker per node, one evaluation thread per CPU
# SLURM gives the task (SLURM_CPUS_PER_TASK), dialling the coordinator whose address
# coordinator.sbatch left in COEVO_DIR/coordinator.url on the shared file system.
#
#   sbatch --array=1-32 --cpus-per-task=32 deploy/slurm/workers.sbatch
#
# Settings (environment variables): COEVO_DIR (default ~/coevo-study, as for the
# coordinator), COEVO_BIN (directory of coevo-worker; default: PATH), COEVO_WAIT_SECS (how long
# to wait for the coordinator's address file, default 600).
#
# Each worker exits 0 when the coordinator says the study is complete (or removes its address
# file at the end), so the array ends with the study instead of holding its nodes to the
# wall-time limit; a task that starts after the end exits 0 at once. SIGTERM (scancel, preemption,
# --signal before the limit) drains it: it finishes and reports its jobs first.
#
#SBATCH --job-name=coevo-workers
#SBATCH --array=1-8
#SBATCH --nodes=1
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=32
#SBATCH --mem-per-cpu=512M
#SBATCH --time=7-00:00:00
#SBATCH --signal=B:TERM@90
set -euo pipefail
dir=${COEVO_DIR:-$HOME/coevo-study}
bin=${COEVO_BIN:+$COEVO_BIN/}
wait_secs=${COEVO_WAIT_SECS:-600}
url_file=$dir/coordinator.url
# An array task that starts after the study ended (a busy queue) has nothing to do.
if [ -e "$dir/study.complete" ]; then
  echo "the study in $dir is complete ($dir/study.complete): nothing to do"
  exit 0
fi
waited=0
until [ -s "$url_file" ] && [ -s "$dir/token" ]; do
  if [ "$waited" -ge "$wait_secs" ]; then
    echo "no coordinator address in $url_file after ${wait_secs} s: submit coordinator.sbatch first (same COEVO_DIR)" >&2
    exit 1
  fi
  sleep 2
  waited=$((waited + 2))
done
threads=${SLURM_CPUS_PER_TASK:-}
name=${SLURMD_NODENAME:-$(hostname)}-${SLURM_ARRAY_TASK_ID:-0}
# The address file is read again at every reconnection: a resubmitted coordinator on another
# node is followed; when the coordinator removes it (the study is complete) the worker exits 0.
# A resubmitted coordinator may wait in the queue for long: the workers wait for it for up to
# a week (coevo-worker's default, 10 minutes, is for a coordinator that is gone for good);
# the address file's removal at the study's end still ends them at once.
args=(--coordinator-file "$url_file" --token-file "$dir/token" --name "$name" --drain-timeout-secs 60
  --coordinator-gone-secs 604800)
# Without SLURM_CPUS_PER_TASK the worker takes its cgroup's CPU quota if it has one, else the
# CPUs it may run on (SLURM's cpuset for the job).
if [ -n "$threads" ]; then args+=(--threads "$threads"); fi
echo "coevo worker (SLURM job ${SLURM_JOB_ID:-none}, array task ${SLURM_ARRAY_TASK_ID:-none}): ${bin}coevo-worker ${args[*]}"
exec "${bin}coevo-worker" "${args[@]}"
