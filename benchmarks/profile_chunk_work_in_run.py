"""What the run's thread spends between the step loop's chunks in a whole run, where helper
threads (the observers, the preload) compete for the GIL: a `runout run --preset
paper-mono-a1.1` in this process (settled cache off), with wrappers counting and timing
the guards (RunGuards.__call__), Simulation.check_finite, kinetic_energy_j and step
(docs/benchmarks.md, "Why the product path is as it is: guards in compiled passes").
Run it once per source tree, alternating:

    PYTHONPATH=/tmp/base python benchmarks/profile_chunk_work_in_run.py
    PYTHONPATH=/tmp/new  python benchmarks/profile_chunk_work_in_run.py

The first run of a tree compiles its kernels; take the later ones.
"""
import os
import sys
import tempfile
import time

os.environ["RUNOUT_SETTLED_CACHE_DIR"] = "off"

from engine import guards, simulation

totals = {}


def timed(cls, name, label):
    real = getattr(cls, name)

    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return real(*args, **kwargs)
        finally:
            calls, seconds = totals.get(label, (0, 0.0))
            totals[label] = (calls + 1, seconds + time.perf_counter() - t0)

    setattr(cls, name, wrapper)


timed(guards.RunGuards, "__call__", "guards")
timed(simulation.Simulation, "check_finite", "check_finite")
timed(simulation.Simulation, "kinetic_energy_j", "kinetic_energy_j")
timed(simulation.Simulation, "step", "step")

from runout.interfaces.cli import main

with tempfile.TemporaryDirectory() as out:
    t0 = time.perf_counter()
    try:
        main(["run", "--preset", "paper-mono-a1.1", "--out", os.path.join(out, "run"), "--quiet"])
    except SystemExit:
        pass
    whole = time.perf_counter() - t0
tree = os.path.basename(os.environ.get("PYTHONPATH", "").rstrip("/")) or "."
print(f"tree {tree}: whole run {whole:.2f} s (in this process)", file=sys.stderr)
for label, (calls, seconds) in totals.items():
    print(f"  {label:17s} {calls:5d} calls {seconds:7.3f} s  {seconds / calls * 1e6:8.1f} us a call",
          file=sys.stderr)
