"""The observers' helper thread against measuring each frame on the run's own thread
(docs/benchmarks.md, "Why the product path is as it is: observers on a helper thread"):
paper-mono-a1.1's collapse through runout.pipeline.simulate,
the frames streamed to HDF5 as `runout run` does, both ways interleaved in one process;
wall and CPU seconds of each round, then the minimum, median and ratio.

    python benchmarks/bench_observer_thread.py [--rounds 6]

"Inline" replaces Observers._submit with a direct call, the code path before the helper.
The settled column comes from the settled-column cache (filled by the first round), so
the rounds time the collapse and its observers.
"""
import argparse
import statistics
import tempfile
import time
from pathlib import Path

from api_schemas import get_preset
from runout.observers import Observers
from runout.pipeline import simulate
from runout.plan import plan
from runout.writers.h5frames import FrameStream


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=6)
    args = parser.parse_args()
    req = get_preset("paper-mono-a1.1")
    the_plan = plan(req)
    helper = Observers._submit
    modes = {"helper thread": helper, "inline": lambda self, measure, snap: measure(snap)}
    times: dict[str, list[tuple[float, float]]] = {m: [] for m in modes}
    steps = 0
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds + 1):  # round 0 warms the kernels and the settled cache
            for mode, submit in modes.items():
                Observers._submit = submit
                stream = FrameStream(Path(tmp) / "frames.h5")
                t0, c0 = time.perf_counter(), time.process_time()
                outcome = simulate(req, the_plan, req.run.seed, outputs_stored=True, stream=stream)
                wall, cpu = time.perf_counter() - t0, time.process_time() - c0
                stream.discard()
                steps = outcome.collapse.steps * outcome.sim.particle_count
                if r:
                    times[mode].append((wall, cpu))
    Observers._submit = helper
    print(f"paper-mono-a1.1 collapse, {steps:.3g} particle-steps a round, {args.rounds} rounds")
    for mode, rounds in times.items():
        walls = [w for w, _ in rounds]
        print(f"  {mode:13s} wall min {min(walls):.3f} s median {statistics.median(walls):.3f} s "
              f"({steps / min(walls):.3g} particle-steps/s), CPU median "
              f"{statistics.median(c for _, c in rounds):.3f} s; rounds: "
              + " ".join(f"{w:.2f}" for w in walls))
    a, b = (statistics.median(w for w, _ in times[m]) for m in modes)
    print(f"  helper / inline, median wall: {a / b:.2f}")


if __name__ == "__main__":
    main()
