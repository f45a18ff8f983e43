#!/usr/bin/env bash
# The coevo coordinator as a SLURM job: it runs the study, serves jobs to the worker array
# (workers.sbatch) and stores everything in one SQLite file on the shared file system.
#
#   sbatch deploy/slurm/coordinator.sbatch           # then: sbatch deploy/slurm/workers.sbatch
#
# Settings (environment variables; sbatch passes the submitting shell's environment):
#   COEVO_DIR         shared directory for the database, token and address (default ~/coevo-study)
#   COEVO_STUDY_ARGS  the study, for a new database (default: --preset paper --runs 10 --seed 1)
#   COEVO_PORT        the port workers dial (default 50051)
#   COEVO_JOURNAL     SQLite journal mode: delete (default here: safe on NFS and Lustre) or wal
#                     (only when COEVO_DIR is on a local disk)
#   COEVO_BIN         directory holding coevo and coevo-worker (default: found on PATH)
#
# The token is made once (COEVO_DIR/token, readable only by you) and the address is handed to
# the workers through COEVO_DIR/coordinator.url. Resubmitting the script resumes the study from
# its database (also after the wall-time limit: --signal sends SIGTERM 120 s before it, the
# coordinator stores the results in flight and exits 0). When the study is complete the
# coordinator exits 0 and tells its workers, which exit 0 too; the script then removes the
# address file and leaves COEVO_DIR/study.complete, so late array tasks exit 0 at once.
#
#SBATCH --job-name=coevo-coordinator
#SBATCH --nodes=1
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=2
#SBATCH --mem=4G
#SBATCH --time=7-00:00:00
#SBATCH --signal=B:TERM@120
set -euo pipefail
dir=${COEVO_DIR:-$HOME/coevo-study}
port=${COEVO_PORT:-50051}
journal=${COEVO_JOURNAL:-delete}
bin=${COEVO_BIN:+$COEVO_BIN/}
read -r -a study <<<"${COEVO_STUDY_ARGS:---preset paper --runs 10 --seed 1}"
mkdir -p "$dir"
token=$dir/token
if [ ! -s "$token" ]; then
  (umask 077 && head -c 24 /dev/urandom | base64 >"$token.tmp" && mv "$token.tmp" "$token")
fi
host=${SLURMD_NODENAME:-$(hostname)}
db=$dir/study.sqlite
# One coordinator per database: a second submission while one runs is refused here, before it
# touches the address file the workers follow (coevo would refuse it too, but later). The
# running coordinator holds an flock on study.sqlite.lock; `flock -n` tries it and lets go
# (status 75 only when it is held: a file system without locks, where coevo itself only
# warns, is not a reason to refuse).
held=0
if [ -e "$db.lock" ]; then
  flock -n -E 75 "$db.lock" true || held=$?
fi
if [ "$held" = 75 ]; then
  echo "refusing to start: $db is in use by another coordinator ($(cat "$db.lock" 2>/dev/null || echo unknown)); scancel it first, or set another COEVO_DIR" >&2
  exit 1
fi
rm -f "$dir/study.complete"
# Written before the coordinator listens: workers retry until it does (and follow the file
# when a resubmission lands on another node).
echo "http://$host:$port" >"$dir/coordinator.url.tmp"
mv "$dir/coordinator.url.tmp" "$dir/coordinator.url"
if [ -s "$db" ]; then
  args=(study --resume --db "$db")
else
  args=(study "${study[@]}" --db "$db")
fi
args+=(--listen "0.0.0.0:$port" --local-threads 0 --token-file "$token"
  --journal-mode "$journal" --drain-timeout-secs 60)
echo "coevo coordinator (SLURM job ${SLURM_JOB_ID:-none}) on $host: ${bin}coevo ${args[*]}"
# Not exec'd: when the study is complete the script removes the address file and leaves a
# marker, so workers still waiting and array tasks that start later exit 0. Signals (the
# wall-time --signal, scancel) are passed on to the coordinator, which drains.
"${bin}coevo" "${args[@]}" &
pid=$!
trap 'kill -TERM "$pid" 2>/dev/null' TERM INT
set +e
wait "$pid"
status=$?
# A trapped signal interrupts `wait` (status 128+n): wait again for the coordinator's own exit
# status (127 means it was already collected: then the first status stands).
if [ "$status" -gt 128 ]; then
  wait "$pid"
  again=$?
  [ "$again" = 127 ] || status=$again
fi
set -e
# The status is read whole, not piped into `grep -q`: under pipefail, grep quitting at its
# match could fail the pipeline (the writer's broken pipe) and leave no marker.
if [ "$status" = 0 ]; then
  state=$("${bin}coevo" status --db "$db" --json || true)
  if [[ $state == *'"complete": true'* ]]; then
    touch "$dir/study.complete"
    rm -f "$dir/coordinator.url"
    echo "the study is complete: $db"
  fi
fi
exit "$status"
