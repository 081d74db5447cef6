"""Scale ladder through the product path (issue 9 §5): `runout run` at growing N, 1 and 2 threads.

    python benchmarks/bench_ladder.py                         # N = 1e3, 1e4; threads 1, 2
    python benchmarks/bench_ladder.py --sizes 1000 10000 100000 --threads 1 2

The seed's paper-mono-a1.1 column with its reservoir length, column and channel height
and channel length scaled by sqrt(N / 500) (the width stays 0.15 m: quasi-2D), a short
collapse (`--end-time`, default 0.2 s, stop at rest off), outputs ["runout"], the settled
cache off (every run settles). Each point is a fresh process; reported: its wall time to
the answer, the particle-steps/s of its stepping (result.json cost), the threads that ran
(cost.threads) and its peak RSS (getrusage of the child).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def scene(n: int, end_time_s: float) -> dict:
    from api_schemas import get_preset

    body = get_preset("paper-mono-a1.1").as_json()
    s = math.sqrt(n / 500.0)
    ch = body["scene"]["channel"]
    for k in ("length_m", "height_m", "reservoir_length_m"):
        ch[k] = round(ch[k] * s, 4)
    body["scene"]["particles"]["count"] = n
    body["run"].update(end_time_s=end_time_s, stop_at_rest=False, output_interval_s=end_time_s / 4)
    body["outputs"] = ["runout"]
    return body


def run(scene_path: Path, out: Path, threads: int) -> dict:
    env = {**os.environ, "RUNOUT_SETTLED_CACHE_DIR": "off"}
    command = [sys.executable, "-m", "runout.cli", "run", str(scene_path), "--out", str(out), "--quiet",
               "--json", "--ignore-limits", "--threads", str(threads)]
    t0 = time.perf_counter()
    proc = subprocess.Popen(command, env=env, stdout=subprocess.PIPE)
    stdout = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if status != 0:
        raise SystemExit(f"{command} failed with status {status}")
    cost = json.loads(stdout)["cost"]
    return {"wall_s": wall, "peak_rss_bytes": usage.ru_maxrss * 1024, **cost}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--end-time", type=float, default=0.2)
    ap.add_argument("--json")
    args = ap.parse_args()
    rows = []
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.sizes:
            path = Path(tmp) / f"scene_{n}.json"
            path.write_text(json.dumps(scene(n, args.end_time)))
            for t in args.threads:
                r = {"n": n, "threads_asked": t, **run(path, Path(tmp) / f"out_{n}_{t}", t)}
                rows.append(r)
                print(f"  N={n} --threads {t}: wall {r['wall_s']:.1f} s, {r['particle_steps']:.3g} particle-steps, "
                      f"{r['particle_steps_per_s']:.3g} particle-steps/s, cost.threads {r['threads']}, "
                      f"peak RSS {r['peak_rss_bytes'] / 2**20:.0f} MB", flush=True)
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print("| N | --threads | cost.threads | wall to answer [s] | particle-steps | particle-steps/s | "
          "peak RSS [MB] |\n|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['n']} | {r['threads_asked']} | {r['threads']} | {r['wall_s']:.1f} | {r['particle_steps']:.3g} | "
              f"{r['particle_steps_per_s']:.3g} | {r['peak_rss_bytes'] / 2**20:.0f} |")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
