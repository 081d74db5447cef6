"""Hostile request bodies against a live API: the 4xx's time and size, and how long an
unrelated caller waits meanwhile (issue 32, item 1).

Starts `runout serve --no-worker` on a free loopback port with its own data directory,
then for each hostile body: one request alone (status, seconds, bytes of the answer),
and `--clients` threads looping it for `--seconds` while the main thread polls
`/healthz` and `GET /v1/presets` (p50, p99, max latency). Loopback only, bounded in time.

    python benchmarks/bench_hostile_bodies.py [--clients 4] [--seconds 10]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

from _service import free_port

REPO = Path(__file__).resolve().parents[1]


def preset_body(url: str, key: str) -> dict:
    return httpx.get(f"{url}/v1/presets/paper-mono-a1.1", headers={"Authorization": f"Bearer {key}"}).json()


def hostile_bodies(scene: dict) -> dict[str, tuple[bytes, bool]]:
    """name -> (body, authenticated)."""
    outputs = dict(scene, outputs=["zz"] * 150_000)
    unknown = dict(scene, **{f"k{i}": 1 for i in range(70_000)})
    deep_unknown = json.loads(json.dumps(scene))
    deep_unknown["scene"]["channel"].update({f"x{i}": 1 for i in range(70_000)})
    seeds = json.loads(json.dumps(scene))
    seeds["run"]["seeds"] = ["x"] * 150_000
    return {
        "outputs x 150000": (json.dumps(outputs).encode(), True),
        "70000 unknown keys (top)": (json.dumps(unknown).encode(), True),
        "70000 unknown keys (channel)": (json.dumps(deep_unknown).encode(), True),
        "run.seeds x 150000 strings": (json.dumps(seeds).encode(), True),
        "outputs x 150000, no key": (json.dumps(outputs).encode(), False),
    }


def latencies(url: str, path: str, headers: dict, stop: threading.Event) -> list[float]:
    out = []
    with httpx.Client(timeout=60) as client:
        while not stop.is_set():
            t0 = time.perf_counter()
            client.get(url + path, headers=headers)
            out.append(time.perf_counter() - t0)
            time.sleep(0.02)
    return out


def pct(values: list[float], q: float) -> float:
    if len(values) < 2:
        return (values or [float("nan")])[0]
    return statistics.quantiles(values, n=100, method="inclusive")[int(q) - 1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=4)
    parser.add_argument("--seconds", type=float, default=10.0)
    args = parser.parse_args()

    port = free_port()
    url = f"http://127.0.0.1:{port}"
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / ".runout"
        env = dict(os.environ, RUNOUT_DATA_DIR=str(data), RUNOUT_ALLOW_ANONYMOUS="false")
        server = subprocess.Popen(["runout", "serve", "--no-worker", "--port", str(port),
                                   "--log-level", "warning"], cwd=tmp, env=env,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            key_file = data / "local-api-key"
            deadline = time.monotonic() + 60
            while True:
                try:
                    if key_file.exists() and httpx.get(url + "/healthz", timeout=1).status_code == 200:
                        break
                except httpx.HTTPError:
                    pass
                if time.monotonic() > deadline:
                    raise SystemExit("the service did not start")
                time.sleep(0.2)
            key = key_file.read_text().strip()
            auth = {"Authorization": f"Bearer {key}"}
            json_headers = {"Content-Type": "application/json"}
            scene = preset_body(url, key)
            print(f"host: {os.uname().nodename}, {os.cpu_count()} cores; {args.clients} clients x "
                  f"{args.seconds:g} s per body")
            print("| body | bytes sent | status | answer [s] | answer bytes | /healthz p50 / p99 / max [s] "
                  "| /v1/presets p50 / p99 / max [s] |")
            print("|---|---|---|---|---|---|---|")
            for name, (body, authenticated) in hostile_bodies(scene).items():
                headers = {**json_headers, **(auth if authenticated else {})}
                t0 = time.perf_counter()
                answer = httpx.post(url + "/v1/simulations", content=body, headers=headers, timeout=120)
                alone = time.perf_counter() - t0
                stop = threading.Event()

                def hammer() -> None:
                    with httpx.Client(timeout=120) as client:
                        while not stop.is_set():
                            client.post(url + "/v1/simulations", content=body, headers=headers)

                hammers = [threading.Thread(target=hammer, daemon=True) for _ in range(args.clients)]
                for thread in hammers:
                    thread.start()
                results: dict[str, list[float]] = {}
                pollers = [threading.Thread(target=lambda p=p: results.__setitem__(
                    p, latencies(url, p, auth, stop)), daemon=True) for p in ("/healthz", "/v1/presets")]
                for thread in pollers:
                    thread.start()
                time.sleep(args.seconds)
                stop.set()
                for thread in hammers + pollers:
                    thread.join(timeout=180)
                h, p = results.get("/healthz", []), results.get("/v1/presets", [])
                print(f"| {name} | {len(body):,} | {answer.status_code} | {alone:.3f} | {len(answer.content):,} "
                      f"| {pct(h, 50):.3f} / {pct(h, 99):.3f} / {max(h, default=float('nan')):.3f} "
                      f"| {pct(p, 50):.3f} / {pct(p, 99):.3f} / {max(p, default=float('nan')):.3f} |", flush=True)
        finally:
            server.terminate()
            server.wait(timeout=30)
    return 0


if __name__ == "__main__":
    sys.exit(main())
