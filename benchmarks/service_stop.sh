#!/usr/bin/env bash
# Shutdown and liveness of `runout serve` (embedded) by hand, with the default settings
# (RUNOUT_SHUTDOWN_GRACE_S=10, RUNOUT_LEASE_S=30, RUNOUT_PROGRESS_INTERVAL_S=0.5), on the
# seed's preset paper-mono-a1.1, in a fresh data directory under the current directory:
#   1. SIGTERM to `runout serve` mid-job: exit status, seconds to exit, children left,
#      "leaked semaphore" lines, the job's state; then a restart resumes the job.
#   2. SIGKILL to the worker process mid-job: seconds until the job resource says
#      progress.stale, until it is re-queued, and its end.
# Run: cd "$(mktemp -d)" && /path/to/runout/benchmarks/service_stop.sh
set -u
export RUNOUT_DATA_DIR=$PWD/.runout
PORT=${PORT:-8765}
URL=http://127.0.0.1:$PORT
start() { runout serve --port "$PORT" >> serve.log 2>&1 & SERVE=$!; until curl -sf "$URL/healthz" >/dev/null; do sleep 0.2; done; }
job() { curl -s -H "$H" "$URL/v1/simulations/$ID"; }
field() { job | python -c "import json,sys; j=json.load(sys.stdin); print($1)"; }
submit() { ID=$(curl -s -H "$H" -H 'Content-Type: application/json' --data @scene.json "$URL/v1/simulations" \
                | python -c 'import json,sys; print(json.load(sys.stdin)["id"])'); }
past() { until [ "$(field "j['progress']['fraction'] > $1")" = True ]; do sleep 0.2; done; }
now() { date +%s.%N; }
secs() { python -c "print(round($2 - $1, 2))"; }

start
KEY=$(cat .runout/local-api-key); H="Authorization: Bearer $KEY"
curl -s -H "$H" "$URL/v1/presets/paper-mono-a1.1" > scene.json

echo "== 1. SIGTERM to runout serve mid-job"
submit; past 0.4
KIDS=$(ps -o pid= --ppid $SERVE | tr '\n' ' ')
echo "fraction $(field "round(j['progress']['fraction'], 2)"); children of runout serve: $KIDS"
T0=$(now); kill -TERM $SERVE; wait $SERVE; RC=$?; T1=$(now)
echo "exit status $RC after $(secs $T0 $T1) s"
sleep 1; ALIVE=0; for k in $KIDS; do [ -e /proc/$k ] && [ "$(cut -d")" -f2 /proc/$k/stat | cut -d" " -f2)" != Z ] && ALIVE=$((ALIVE + 1)); done
echo "children still alive 1 s later: $ALIVE; 'leaked semaphore' lines: $(grep -c 'leaked semaphore' serve.log)"
grep -E "handed back|runner stopped in" serve.log | sed 's/^.*INFO //'
python -c "import sqlite3; print('stored state, attempt:', sqlite3.connect('.runout/jobs.sqlite3').execute(\"select state, attempt from jobs where id='$ID'\").fetchone())"
start
until [ "$(field "j['state']")" = succeeded ]; do sleep 0.5; done
echo "after the restart: $(field "j['state'], 'attempt', j['attempt']"), resumed from t = $(curl -s -H "$H" "$URL/v1/simulations/$ID/result" | python -c 'import json,sys; t=json.load(sys.stdin)["cost"]["resumed_from_checkpoint_at_s"]; print("(not resumed: the job ended before the stop)" if t is None else round(t, 3))') s"

echo "== 2. SIGKILL to the worker mid-job"
submit; past 0.2
# The worker process that holds the job's lease (with several workers the first child of
# runout serve may be an idle one, and the job would never go stale): the store's
# lease_owner is the worker id host:pid:nonce (worker/process.py).
OWNER=$(python -c "import sqlite3; print(sqlite3.connect('.runout/jobs.sqlite3').execute(\"select lease_owner from jobs where id='$ID'\").fetchone()[0] or '')")
WORKER=${OWNER#*:}; WORKER=${WORKER%%:*}
case "$WORKER" in ''|*[!0-9]*) echo "no lease owner for job $ID (got '$OWNER')"; kill -TERM $SERVE; exit 1;; esac
echo "lease owner $OWNER: worker pid $WORKER (children of runout serve: $(ps -o pid= --ppid $SERVE | tr '\n' ' '))"
T0=$(now); kill -KILL "$WORKER"
until [ "$(field "j['progress']['stale']")" = True ]; do sleep 0.2; done; T1=$(now)
echo "stale after $(secs $T0 $T1) s: $(field "j['state'], 'eta_s', j['progress']['eta_s'], 'updated_at', j['updated_at'], 'lease_expires_at', j['lease_expires_at']")"
until [ "$(field "j['state'] != 'running' or j['attempt'] > 1")" = True ]; do sleep 0.2; done; T2=$(now)
echo "re-queued after $(secs $T0 $T2) s"
until [ "$(field "j['state'] in ('succeeded', 'failed')")" = True ]; do sleep 0.5; done; T3=$(now)
echo "ended after $(secs $T0 $T3) s: $(field "j['state'], 'attempt', j['attempt'], 'stale', j['progress']['stale']")"
kill -TERM $SERVE; wait $SERVE
