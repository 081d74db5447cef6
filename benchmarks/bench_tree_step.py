"""One source tree's step rate on the settled box of bench_lammps.py (min ms per step over
rounds, CPU time), for A/B runs of trees whose kernels differ in signature or array layout
(docs/benchmarks.md, "Methods"). Run it once per tree, alternating:

    PYTHONPATH=/tmp/base python benchmarks/bench_tree_step.py 100000 30 4 [full|sliding|normal]
    PYTHONPATH=/tmp/new  python benchmarks/bench_tree_step.py 100000 30 4 [full|sliding|normal]

The law (default full, the seed's) is benchmarks/_scenes.law_variant's; the line ends with
the engine's array bytes a particle.
"""
import os, sys, time
tree = os.environ["PYTHONPATH"]
sys.path.insert(0, os.path.join(tree, "benchmarks"))
import _scenes as S
n = int(sys.argv[1]); steps = int(sys.argv[2])
law = sys.argv[4] if len(sys.argv) > 4 else "full"
sim = S.box_simulation(S.settled_box(n, log=lambda *a: None), S.law_variant(law))
sim.step(5)
best = 1e9
for r in range(int(sys.argv[3])):
    t0 = time.process_time(); sim.step(steps); best = min(best, (time.process_time() - t0) / steps)
print(os.path.basename(tree), n, law, f"{best*1e3:.3f} ms/step min, {n/best:.3g} particle-steps/CPU-s", "walls", len(sim.walls), "wall list/particle", (sim.wl_start[-1] / n) if hasattr(sim, "wl_start") else "-",
      f"array bytes/particle {S.array_bytes(sim) / n:.0f}")
