"""One source tree's step in the seed's collapse (paper-mono-a1.1, N = 500): the state at
0.3 s (flowing) and 1.2 s (mostly a deposit) after the release, min of 5 rounds of 1500
steps, CPU time, us a step and particle-steps/CPU-s
(docs/benchmarks.md, "Why the kernel is as it is: the cell list and the fused kick-kick-drift"). The
settled column comes from the settled-column cache (RUNOUT_SETTLED_CACHE_DIR, default
/tmp/runout-bench/settled: filled on the first run). Run it once per tree, alternating:

    PYTHONPATH=/tmp/base python benchmarks/bench_collapse_step.py
    PYTHONPATH=/tmp/new  python benchmarks/bench_collapse_step.py
"""
import os
import time

os.environ.setdefault("RUNOUT_SETTLED_CACHE_DIR", "/tmp/runout-bench/settled")

from api_schemas import get_preset
from runout.pipeline import _load_kernels, prepared_column
from runout.plan import plan

request = get_preset("paper-mono-a1.1")
_load_kernels(request)
sim = prepared_column(request, plan(request), request.run.seed).sim
n = len(sim.rad)
line = []
for t_s in (0.3, 1.2):
    sim.step(round((t_s - sim.time_s) / sim.dt_s))
    best = 1e9
    for _ in range(5):
        t0 = time.process_time()
        sim.step(1500)
        best = min(best, (time.process_time() - t0) / 1500)
    line.append(f"t = {t_s} s: {best * 1e6:.2f} us a step, {n / best:.3g} particle-steps/CPU-s")
tree = os.path.basename(os.environ.get("PYTHONPATH", "").rstrip("/")) or "."
print(f"{tree}: " + "; ".join(line))
