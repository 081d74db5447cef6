"""What the settled-column cache saves (issue 9): a repeated request and a repeated study.

Whole `runout` processes with a fresh cache folder: paper-mono-a1.1 run twice, then a
study of it (levels t_c/20 and t_c/50, seeds 1 and 2, plus its stop-at-rest reference
run) twice. Prints wall time and the particle-steps each computed.

    python benchmarks/bench_settled_cache.py
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from api_schemas import get_preset


def timed(command: list[str], env: dict) -> float:
    t0 = time.perf_counter()
    subprocess.run(command, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        env = {**os.environ, "RUNOUT_SETTLED_CACHE_DIR": str(tmp / "settled")}
        scene = tmp / "scene.json"
        scene.write_text(json.dumps(get_preset("paper-mono-a1.1").as_json()))
        study = tmp / "study.json"
        study.write_text(json.dumps({**get_preset("paper-mono-a1.1").as_json(),
                                     "levels_dt_fraction_of_tc": [0.05, 0.02], "seeds": [1, 2]}))
        cli = [sys.executable, "-m", "runout.interfaces.cli"]
        print("| what | first [s] | again [s] | particle-steps first | again | settling reused |")
        print("|---|---|---|---|---|---|")
        walls, results = [], []
        for i in range(2):
            out = tmp / f"run{i}"
            walls.append(timed([*cli, "run", str(scene), "--out", str(out), "--quiet"], env))
            results.append(json.loads((out / "result.json").read_text()))
        print(f"| paper-mono-a1.1, `runout run` | {walls[0]:.1f} | {walls[1]:.1f} | "
              f"{results[0]['cost']['particle_steps']:.3g} | {results[1]['cost']['particle_steps']:.3g} | "
              f"{results[1]['column']['settling']['reused_from_cache']} |")
        walls = []
        for i in range(2):
            walls.append(timed([*cli, "study", str(study), "--out", str(tmp / f"study{i}"), "--quiet"], env))
        entries = len(list((tmp / "settled").glob("*.pickle")))
        print(f"| study (2 levels x 2 seeds + reference), `runout study` | {walls[0]:.1f} | {walls[1]:.1f} | | | "
              f"{entries} packings cached |")


if __name__ == "__main__":
    main()
