"""Peak memory and stored bytes of a run against its number of output frames (issue 10).

Each point is a fresh `runout run` process (the product path) on paper-mono-a1.1 cut to
`--end-time` s, with fields, particles, profiles and peaks, at 10, 100 and 1000 output
frames (trajectories at every output). Reports the child's peak RSS (getrusage), the
bytes written, and the admission estimate (service.cost) beside them.

    python benchmarks/bench_memory.py [--frames 10 100 1000] [--end-time 0.5]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def scene(end_time_s: float, frames: int) -> dict:
    from api_schemas import get_preset

    body = get_preset("paper-mono-a1.1").as_json()
    interval = end_time_s / frames
    body["run"].update(end_time_s=end_time_s, output_interval_s=interval, trajectory_interval_s=interval)
    body["outputs"] = ["runout", "profiles", "fields", "peaks", "particles"]
    return body


def peak_rss_of(command: list[str], env: dict) -> tuple[float, float]:
    """(peak RSS in bytes, wall seconds) of one child process."""
    t0 = time.perf_counter()
    pid = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL).pid
    _, status, usage = os.wait4(pid, 0)
    if status != 0:
        raise SystemExit(f"{command} failed with status {status}")
    return usage.ru_maxrss * 1024.0, time.perf_counter() - t0


def du(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, nargs="+", default=[10, 100, 1000])
    parser.add_argument("--end-time", type=float, default=0.5)
    parser.add_argument("--json", help="write the rows here too")
    args = parser.parse_args()

    from api_schemas import SimulationRequest
    from service import cost
    from service.settings import Settings

    rows = []
    print("| frames | peak RSS [MB] | estimated memory [MB] | written [MB] | estimated output [MB] "
          "| result.h5 [MB] | wall [s] |")
    print("|---|---|---|---|---|---|---|")
    for frames in args.frames:
        body = scene(args.end_time, frames)
        estimate = cost.estimate(SimulationRequest.model_validate(body), Settings())
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "scene.json"
            path.write_text(json.dumps(body))
            out = Path(tmp) / "out"
            rss, wall = peak_rss_of([sys.executable, "-m", "runout.interfaces.cli", "run", str(path), "--out", str(out),
                                     "--quiet", "--ignore-limits"], dict(os.environ))
            written, h5 = du(out), (out / "result.h5").stat().st_size
        row = {"frames": frames, "peak_rss_bytes": rss, "estimated_memory_bytes": estimate.worker_memory_bytes,
               "written_bytes": written, "estimated_output_bytes": estimate.output_bytes,
               "result_h5_bytes": h5, "wall_s": wall}
        rows.append(row)
        print(f"| {frames} | {rss / 1e6:.0f} | {estimate.worker_memory_bytes / 1e6:.0f} | {written / 1e6:.1f} "
              f"| {estimate.output_bytes / 1e6:.1f} | {h5 / 1e6:.1f} | {wall:.1f} |", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
