"""One source tree's step rate on the settled box of bench_lammps.py (min ms per step over
rounds, CPU time), for A/B runs of trees whose kernels differ in signature (docs/benchmarks.md
section l). Run it once per tree, alternating:

    PYTHONPATH=/tmp/base python benchmarks/bench_tree_step.py 100000 30 4
    PYTHONPATH=/tmp/new  python benchmarks/bench_tree_step.py 100000 30 4
"""
import os, sys, time
tree = os.environ["PYTHONPATH"]
sys.path.insert(0, os.path.join(tree, "benchmarks"))
import _scenes as S
n = int(sys.argv[1]); steps = int(sys.argv[2])
sim = S.box_simulation(S.settled_box(n, log=lambda *a: None), S.law_variant("full"))
sim.step(5)
best = 1e9
for r in range(int(sys.argv[3])):
    t0 = time.process_time(); sim.step(steps); best = min(best, (time.process_time() - t0) / steps)
print(os.path.basename(tree), n, f"{best*1e3:.3f} ms/step min, {n/best:.3g} particle-steps/CPU-s", "walls", len(sim.walls), "wall list/particle", (sim.wl_start[-1] / n) if hasattr(sim, "wl_start") else "-")
