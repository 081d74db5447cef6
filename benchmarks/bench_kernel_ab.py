"""Kernel candidates A/B: copies of the template package (engine/kernels/template/) stepped against the engine's own kernel on
one state, interleaved, the minimum over rounds (robust to a noisy host; docs/benchmarks.md,
"Why the kernel is as it is: springs gathered in pair_terms").

    python benchmarks/bench_kernel_ab.py --scene flow --sizes 1000 10000 --templates /tmp/old_template
    python benchmarks/bench_kernel_ab.py --scene box --sizes 100000 --steps 20 --rounds 7 --templates A/ B/

Scenes: `flow`, the dam break of bench_per_core.py (settled box, +x wall removed, flowed
3e7/N particle-steps); `box`, the settled box of bench_lammps.py. Each candidate steps its
own deep copy (benchmarks/bench_per_core.py `with_template`), `--steps` steps per round,
round after round, the order reversed every other round. Prints ms per step (min and
median of the rounds), particle-steps per CPU-second and head / candidate from the minima.
No test asserts on any figure.
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time
from pathlib import Path

import _scenes as S
import bench_per_core as B


def state(scene: str, n: int):
    if scene == "flow":
        return B.flowing(n, max(300, int(3e7 // n)), log=lambda *a: None)
    sim = S.box_simulation(S.settled_box(n, log=lambda *a: None), S.law_variant("full"))
    sim.step(5)
    return sim


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", choices=["flow", "box"], default="flow")
    ap.add_argument("--sizes", nargs="*", type=int, default=[10000])
    ap.add_argument("--steps", type=int, default=None, help="per round; default 5e5 / N, >= 10")
    ap.add_argument("--rounds", type=int, default=11)
    ap.add_argument("--templates", nargs="*", type=Path, default=[])
    a = ap.parse_args()
    print(f"load average before: {S.load_average()}")
    for n in a.sizes:
        sim = state(a.scene, n)
        steps = a.steps or max(10, int(5e5 // n))
        runs = {"head": copy.deepcopy(sim), **{t.stem: B.with_template(sim, t) for t in a.templates}}
        times = {k: [] for k in runs}
        for r in range(a.rounds):
            for k in (list(runs) if r % 2 == 0 else list(runs)[::-1]):
                t0 = time.process_time()
                runs[k].step(steps)
                times[k].append((time.process_time() - t0) / steps)
        head = min(times["head"])
        print(f"\n## {a.scene}, N={n}: {steps} steps x {a.rounds} rounds")
        print("| kernel | min ms/step | median ms/step | particle-steps/CPU-s (min) | head / this |")
        print("|---|---|---|---|---|")
        for k, v in times.items():
            print(f"| {k} | {min(v) * 1e3:.3f} | {statistics.median(v) * 1e3:.3f} | {n / min(v):.3g} | "
                  f"{head / min(v):.3f} |")


if __name__ == "__main__":
    main()
