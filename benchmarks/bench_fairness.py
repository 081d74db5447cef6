"""How long a small job of tenant B waits behind tenant A's sweeps or ensembles (issue 32,
item 5): B's wait before and after fair claiming, in runs of A.

Starts `runout serve` (the embedded local runner over SQLite, `--workers` worker
processes) on a free loopback port with its own data directory, lets tenant A (the
`local` key) submit `--families` sweeps (or ensembles) of `--runs` runs each, waits until
A's first run has started, then tenant B submits one tiny simulation. Reports B's wait
(started_at - created_at), its run time, A's median run time and how many of A's runs
started before B's; one JSON line. Run it from a checkout (the repository it sits in is
the code measured):

    python benchmarks/bench_fairness.py [--families 3] [--runs 33] [--kind ensemble|sweep] [--workers 1]
                                        [--a-end-time-s 0.3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

from _service import free_port, tiny_request

REPO = Path(__file__).resolve().parents[1]


def family(kind: str, runs: int, index: int, end_time_s: float) -> tuple[str, dict]:
    scene = tiny_request()
    scene["run"].update(end_time_s=end_time_s, stop_at_rest=False)  # each of A's runs the whole end_time_s
    if kind == "sweep":
        return "/v1/sweeps", {"scene": scene, "seeds": [100 * index + s for s in range(runs)],
                              "parameters": [{"path": "scene.contact.tangential.friction", "values": [0.5]}]}
    scene["run"].update(seeds=[100 * index + s for s in range(2, runs)], companion_run=True)
    return "/v1/simulations", scene  # an ensemble: main + companion + one run a seed


def wait_until(predicate, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            if predicate():
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    raise TimeoutError(what)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--families", type=int, default=3)
    parser.add_argument("--runs", type=int, default=33)
    parser.add_argument("--kind", choices=("sweep", "ensemble"), default="ensemble")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--broker", help="a Redis URL: `runout serve --no-worker` + `runout worker` (Celery) "
                        "on a queue of its own, instead of the embedded runner")
    parser.add_argument("--a-end-time-s", type=float, default=0.3, help="simulated time of each of A's runs")
    args = parser.parse_args()
    sys.path.insert(0, str(REPO))
    from service.keys_cli import store_for
    from service.settings import Settings

    data_dir = Path(tempfile.mkdtemp(prefix="bench-fairness-")) / ".runout"
    env = {k: v for k, v in os.environ.items() if not k.startswith("RUNOUT_")}
    env.update(RUNOUT_DATA_DIR=str(data_dir), RUNOUT_WORKER_CONCURRENCY=str(args.workers),
               RUNOUT_POLL_INTERVAL_S="0.1", RUNOUT_MAX_ACTIVE_JOBS_PER_TENANT="1000", PYTHONUNBUFFERED="1",
               PYTHONPATH=str(REPO))
    if args.broker:
        env.update(RUNOUT_BROKER_URL=args.broker, RUNOUT_QUEUE_NAME=f"bench-fairness-{os.getpid()}")
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    log = open(data_dir.parent / "serve.log", "wb")
    data_dir.mkdir(parents=True, exist_ok=True)
    serve = subprocess.Popen([sys.executable, "-m", "runout.interfaces.cli", "serve", "--port", str(port),
                              *(["--no-worker"] if args.broker else [])], cwd=REPO, env=env,
                             stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    worker = None
    if args.broker:
        worker = subprocess.Popen([sys.executable, "-m", "runout.interfaces.cli", "worker", "--concurrency", str(args.workers)],
                                  cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        wait_until(lambda: httpx.get(f"{url}/healthz").status_code == 200, 120, "the API")
        key_a = (data_dir / "local-api-key").read_text().strip()
        made = subprocess.run([sys.executable, "-m", "runout.interfaces.cli", "keys", "create", "team-b"], cwd=REPO, env=env,
                              capture_output=True, text=True, check=True)
        key_b = made.stdout.strip().splitlines()[-1]
        a = httpx.Client(base_url=url, headers={"Authorization": f"Bearer {key_a}"}, timeout=60)
        b = httpx.Client(base_url=url, headers={"Authorization": f"Bearer {key_b}"}, timeout=60)
        # warm the workers' kernels first (not part of the wait measured)
        warm = [a.post("/v1/simulations", json=tiny_request(seed=99 + i)).json()["id"] for i in range(args.workers)]
        wait_until(lambda: all(a.get(f"/v1/simulations/{j}").json()["state"] == "succeeded" for j in warm), 600,
                   "warm-up")
        parents = []
        for i in range(args.families):
            path, body = family(args.kind, args.runs, i + 1, args.a_end_time_s)
            response = a.post(path, json=body)
            response.raise_for_status()
            parents.append(response.json()["id"])
        store = store_for(Settings(data_dir=data_dir))
        children = lambda: [c for p in parents for c in store.children(p)]  # noqa: E731
        wait_until(lambda: any(c.state != "queued" for c in children()), 120, "A's first run")
        job_b = b.post("/v1/simulations", json=tiny_request(seed=7)).json()["id"]
        wait_until(lambda: store.get_job(job_b).state == "succeeded", 1800, "B's job")
        jb = store.get_job(job_b)
        runs = children()
        done = [c.finished_at - c.started_at for c in runs if c.state == "succeeded"]
        report = {
            "code": str(REPO) + " @ " + subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"],
                                                       capture_output=True, text=True).stdout.strip(),
            "mode": "celery" if args.broker else "embedded", "kind": args.kind, "families": args.families,
            "runs_of_a": len(runs), "workers": args.workers,
            "b_wait_s": round(jb.started_at - jb.created_at, 3),
            "b_run_s": round(jb.finished_at - jb.started_at, 3),
            "a_median_run_s": round(statistics.median(done), 3) if done else None,
            "a_runs_started_before_b": sum(1 for c in runs
                                           if c.started_at is not None and c.started_at < jb.started_at),
        }
        report["b_wait_in_a_runs"] = (round(report["b_wait_s"] / report["a_median_run_s"], 2)
                                      if report["a_median_run_s"] else None)
        print(json.dumps(report), flush=True)
        for p in parents:  # stop A's backlog (the remaining runs are cancelled)
            a.delete(f"/v1/sweeps/{p}" if args.kind == "sweep" else f"/v1/simulations/{p}")
        store.close()
    finally:
        for process in (p for p in (worker, serve) if p is not None):
            process.terminate()
            try:
                process.wait(30)
            except subprocess.TimeoutExpired:
                process.kill()
        log.close()


if __name__ == "__main__":
    main()
