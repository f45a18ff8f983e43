#!/usr/bin/env bash
# The container test: the coevo image (deploy/build-images.sh) run with deploy/compose.yaml, a
# coordinator and two workers on a private network, against a local run of the same study.
#
#   deploy/test-containers.sh        # COEVO_PROFILE=debug reuses the test build (CI does)
#
# Each step prints what it checks; the script stops at the first failure (exit 1) and always
# removes its containers, networks and volumes.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
export COEVO_PROFILE=${COEVO_PROFILE:-debug}
export COEVO_IMAGE=${COEVO_IMAGE:-coevo:latest}
export COEVO_PRESET=smoke COEVO_RUNS=${COEVO_TEST_RUNS:-3} COEVO_SEED=5 RUST_LOG=info
# The finished coordinator's wait for workers that may not have heard the end (default 120 s).
export COEVO_LINGER_SECS=20
BIN=$ROOT/target/$COEVO_PROFILE
P=coevoct$$
TMP=$(mktemp -d)
if docker compose version >/dev/null 2>&1; then COMPOSE=(docker compose); else COMPOSE=(docker-compose); fi
dc() { "${COMPOSE[@]}" -p "$P" -f "$ROOT/deploy/compose.yaml" "$@"; }
ours() { docker ps -aq --filter "label=com.docker.compose.project=$P"; }
local_pid=
cleanup() {
  if [ -n "$local_pid" ]; then kill -KILL "$local_pid" 2>/dev/null || true; wait "$local_pid" 2>/dev/null || true; fi
  dc down -v --remove-orphans -t 3 >/dev/null 2>&1 || true
  ours | xargs -r docker rm -f >/dev/null 2>&1 || true
  docker rm -f "${P}_k8s" >/dev/null 2>&1 || true
  docker network rm "${P}_coevo" >/dev/null 2>&1 || true
  docker volume rm "${P}_coevo-data" >/dev/null 2>&1 || true
  rm -rf "$TMP"
}
trap cleanup EXIT
t0=$(date +%s)
step() { echo "== [$(( $(date +%s) - t0 )) s] $*"; }
fail() { echo "FAIL: $*" >&2; exit 1; }
ok() { echo "   ok: $*"; }
# wait_for SECONDS DESCRIPTION COMMAND...: polls COMMAND every 0.5 s.
wait_for() {
  local limit=$1 what=$2; shift 2
  local end=$(( $(date +%s) + limit ))
  until "$@" >/dev/null 2>&1; do
    [ "$(date +%s)" -lt "$end" ] || fail "timed out after ${limit} s waiting for: $what"
    sleep 0.5
  done
}
logs() { docker logs "$1" 2>&1; }
count() { logs "$1" | grep -c -- "$2" || true; }
# has CONTAINER TEXT: its log holds TEXT (grep reads everything: no SIGPIPE under pipefail).
has() { [ "$(count "$1" "$2")" -ge 1 ]; }
reported() { local n=0; for c in $(ours); do n=$(( n + $(count "$c" "result reported") )); done; echo "$n"; }
healthy() { [ "$(docker inspect -f '{{.State.Health.Status}}' "$1")" = healthy ]; }
at_least() { [ "$("$1")" -ge "$2" ]; }
coordinator() { dc ps -q coordinator; }
exited() { [ "$(docker inspect -f '{{.State.Status}}' "$1")" = exited ]; }
export_containers() {
  dc run --rm --no-deps -T --entrypoint coevo coordinator export individuals --db /data/study.sqlite
}
same_as_local() {
  export_containers >"$TMP/$1.csv"
  [ "$(docker inspect -f '{{.State.ExitCode}}' "$(coordinator)")" = 0 ] || fail "the coordinator exited with an error"
  cmp -s "$TMP/local.csv" "$TMP/$1.csv" || {
    diff "$TMP/local.csv" "$TMP/$1.csv" | head -5 >&2
    fail "$1: the containers' results differ from the local run"
  }
  local dup; dup=$(cut -d, -f1,8 "$TMP/$1.csv" | sort | uniq -d | wc -l)
  [ "$dup" = 0 ] || fail "$1: $dup individuals stored twice"
  ok "$1: $(( $(wc -l <"$TMP/$1.csv") - 1 )) individuals, byte-identical to the local run"
}

# The local reference runs while the image is built (mostly downloads and file copies), and
# is waited for before the containers start, so that they never compete with it for the CPU.
step "local reference (in the background): coevo study --preset smoke --runs $COEVO_RUNS --seed $COEVO_SEED"
RUST_LOG=warn "$BIN/coevo" study --preset smoke --runs "$COEVO_RUNS" --seed "$COEVO_SEED" --db "$TMP/local.sqlite" --quiet >"$TMP/local.log" 2>&1 &
local_pid=$!

step "image"
"$ROOT/deploy/build-images.sh"
head -c 24 /dev/urandom | base64 >"$TMP/token"
chmod 644 "$TMP/token"
export COEVO_TOKEN_FILE=$TMP/token
dc config -q || fail "deploy/compose.yaml is not valid"
ok "deploy/compose.yaml is valid"

step "the local reference"
wait "$local_pid" || { cat "$TMP/local.log" >&2; fail "the local reference study failed"; }
local_pid=
"$BIN/coevo" export individuals --db "$TMP/local.sqlite" >"$TMP/local.csv" || fail "exporting the local reference failed"
ok "$(( $(wc -l <"$TMP/local.csv") - 1 )) individuals"

# One study through everything: a health-gated start, a refused worker, a partition, node loss,
# a drain and a coordinator restart; its results must be byte-identical to the local run's, and
# the worker still running at the end must exit 0 when the coordinator says the study is done.
step "the study: the coordinator container and two worker containers (health-gated start)"
dc up -d --scale worker=2
[ "$(dc ps -q worker | wc -l)" = 2 ] || fail "two workers expected"
wait_for 60 "the coordinator to be healthy" healthy "$(coordinator)"
for w in $(dc ps -q worker); do wait_for 60 "worker $w to be healthy" healthy "$w"; done
ok "the coordinator's and the workers' health checks pass"
read -r w1 w2 <<<"$(dc ps -q worker | tr '\n' ' ')"

step "a worker container without the token is refused"
set +e
docker run --rm --network "${P}_coevo" "$COEVO_IMAGE" --coordinator http://coordinator:50051 >"$TMP/notoken.log" 2>&1
code=$?
set -e
[ "$code" = 3 ] || { cat "$TMP/notoken.log" >&2; fail "a worker without the token exited $code, expected 3 (unauthenticated)"; }
grep -i unauthenticated "$TMP/notoken.log" >/dev/null || fail "the refusal does not say unauthenticated"
ok "exit 3: $(tail -1 "$TMP/notoken.log")"
wait_for 120 "the first results" at_least reported 6

step "partition: worker 1 disconnected for 6 s (its leases expire), then reconnected"
docker network disconnect "${P}_coevo" "$w1"
sleep 6
docker network connect --alias worker "${P}_coevo" "$w1"
wait_for 60 "worker 1 to register again" sh -c "[ \$(docker logs $w1 2>&1 | grep -c ' registered') -ge 2 ]"
has "$(coordinator)" "worker lost" || fail "the coordinator did not notice the partitioned worker"
ok "the coordinator reclaimed the partitioned worker's leases; it registered again"
late=$(count "$w1" "keeping it and retrying")
[ "$late" -ge 1 ] || fail "the partitioned worker kept no result through the partition"
logs "$w1" | sed -n '/keeping it and retrying/,$p' | grep -E "result reported|report not taken" >/dev/null \
  || fail "the partitioned worker did not deliver its kept results after the partition"
ok "$late result(s) finished during the partition were kept and delivered afterwards (accepted if still pending, compared if not)"

step "node loss: docker kill worker 2 mid-run, a new worker joins"
before=$(reported)
docker kill "$w2" >/dev/null
dc run -d --no-deps --name "${P}_extra" worker >/dev/null
w3=${P}_extra
wait_for 60 "results after the kill" at_least reported $(( before + 4 ))
ok "the run goes on without the killed worker"

step "drain: docker stop (SIGTERM) worker 1"
wait_for 60 "worker 1 to be running a job" sh -c "[ \$(docker logs $w1 2>&1 | grep -c 'result reported') -ge 1 ]"
docker stop -t 90 "$w1" >/dev/null
code=$(docker inspect -f '{{.State.ExitCode}}' "$w1")
[ "$code" = 0 ] || fail "the drained worker exited $code, expected 0"
has "$w1" draining || fail "worker 1 did not drain"
has "$w1" deregistered || fail "worker 1 did not deregister"
after=$(logs "$w1" | sed -n '/draining/,$p' | grep -c "result reported" || true)
ok "exit 0 after draining; $after result(s) reported while draining"

step "the coordinator container restarted mid-run: it resumes from its volume"
exited "$(coordinator)" && fail "the study finished before the restart step; raise COEVO_TEST_RUNS"
regs=$(count "$w3" " registered")
# SIGTERM first: the coordinator stops leasing, stores what is in flight and exits 0.
docker restart -t 30 "$(coordinator)" >/dev/null
has "$(coordinator)" "continue with: coevo study --resume" || fail "the coordinator did not stop cleanly on SIGTERM"
ok "the coordinator stopped cleanly on SIGTERM (as PID 1) and said how to resume"
wait_for 120 "the new worker to register with the restarted coordinator" sh -c "[ \$(docker logs $w3 2>&1 | grep -c ' registered') -gt $regs ]"
ok "the workers reconnected"

# A pod of the Kubernetes worker Job that misses the end would, without --exit-code-on-gone 0,
# fail once its coordinator is gone and be restarted for ever (the Job never completing). Run
# a worker container exactly as deploy/k8s/workers.yaml runs it (the Service's name resolved
# to the coordinator container, --coordinator-gone-secs shortened from its 1800 s), cut it off,
# and check that it leaves with status 0: under the manifest's restartPolicy OnFailure the pod
# Succeeded, and a work-queue Job completes once its pods have.
step "a pod of deploy/k8s/workers.yaml cut off from the coordinator leaves and succeeds (exit 0): the Job completes"
mapfile -t k8s_args < <(awk '/^ *args:/{a=1;next} a&&/^ *#/{next} a&&/^ *- /{sub(/^ *- /,""); gsub(/"/,""); print; next} a{exit}' "$ROOT/deploy/k8s/workers.yaml")
shortened=
for i in "${!k8s_args[@]}"; do
  if [ "${k8s_args[$i]}" = --coordinator-gone-secs ]; then k8s_args[$((i + 1))]=8; shortened=1; fi
done
[ -n "$shortened" ] || fail "deploy/k8s/workers.yaml does not set --coordinator-gone-secs"
[ "${k8s_args[0]}" = --coordinator ] || fail "unexpected arguments in deploy/k8s/workers.yaml: ${k8s_args[*]}"
cip=$(docker inspect -f "{{(index .NetworkSettings.Networks \"${P}_coevo\").IPAddress}}" "$(coordinator)")
k8s_host=$(echo "${k8s_args[1]}" | sed -E 's#^https?://([^:/]+).*#\1#')
docker run -d --name "${P}_k8s" --network "${P}_coevo" --add-host "$k8s_host:$cip" \
  -v "$TMP/token:/secrets/token:ro" -e RUST_LOG=info "$COEVO_IMAGE" "${k8s_args[@]}" >/dev/null
w4=${P}_k8s
wait_for 60 "the Kubernetes worker to register" has "$w4" " registered"
w4_id=$(logs "$w4" | grep -o 'worker_id=[^ ]*' | head -1 | cut -d= -f2)
[ -n "$w4_id" ] || fail "the Kubernetes worker's log does not name its worker id"
docker network disconnect "${P}_coevo" "$w4"
wait_for 90 "the cut-off Kubernetes worker to leave" exited "$w4"
code=$(docker inspect -f '{{.State.ExitCode}}' "$w4")
[ "$code" = 0 ] || { logs "$w4" | tail -5 >&2; fail "the cut-off Kubernetes worker exited $code, expected 0 (--exit-code-on-gone 0)"; }
has "$w4" "has been unreachable for" || fail "the Kubernetes worker did not say why it left"
ok "exit 0 after 8 s cut off ($(logs "$w4" | grep -o 'has been unreachable for [0-9]* s' | head -1)): the pod Succeeded"

wait_for 600 "the study to finish" exited "$(coordinator)"
same_as_local study
logs "$(coordinator)" | grep "may not have heard it" | grep -q -- "$w4_id" \
  || fail "the finished coordinator did not wait for the worker that was cut off ($w4_id)"
ok "the finished coordinator waited (--linger-secs $COEVO_LINGER_SECS) for the worker lost near the end ($w4_id): $(logs "$(coordinator)" | grep -o 'waiting up to [0-9]* s for [0-9]* worker(s)' | head -1)"
wait_for 30 "worker 3 to exit when the study is complete" exited "$w3"
[ "$(docker inspect -f '{{.State.ExitCode}}' "$w3")" = 0 ] || fail "worker 3 exited $(docker inspect -f '{{.State.ExitCode}}' "$w3") after the study, expected 0"
has "$w3" "the study is complete" || fail "worker 3 did not say the study is complete"
ok "the worker still running exited 0 when the coordinator said the study is complete"

step "all container checks passed in $(( $(date +%s) - t0 )) s"
