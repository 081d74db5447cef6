"""The seed's channel of mesh walls against its plane walls (issue 27): paper-mono-a1.1 and
paper-mono-a1.1-mesh (the channel from the shipped STL, a rectangle gate removed at t = 0)
at the same seeds, their run-outs L (95% of the mass, the seed's definition) side by side
with the time each took and its particle-steps per second.

    python benchmarks/validation_mesh_channel.py                 # seeds 1 2 3
    python benchmarks/validation_mesh_channel.py --seeds 1 2 3 4 5 --json

Both run as new requests through runout.pipeline.run_request (settled-column cache off), one
after the other in this process, so each pair is measured on the same host in the same run.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import numpy as np

from api_schemas.presets import get_preset
from api_schemas.request import SimulationRequest
from runout.pipeline import run_request


def run(name: str, seed: int) -> dict:
    body = get_preset(name).as_json()
    body["run"]["seed"] = seed
    request = SimulationRequest.model_validate(body)
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        summary = run_request(request, out)
        wall = time.perf_counter() - start
    runout = summary["runout"]["final_m"] if name == "paper-mono-a1.1" else summary["equipment"]["runout"]["final_m"]
    return {"preset": name, "seed": seed, "runout_m": runout, "wall_s": wall,
            "particle_steps_per_s": summary["cost"]["particle_steps_per_s"]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    os.environ["RUNOUT_SETTLED_CACHE_DIR"] = "off"  # every run a new request
    for name in ("paper-mono-a1.1", "paper-mono-a1.1-mesh"):  # compile both before timing
        run(name, args.seeds[0])
    rows = [run(name, seed) for seed in args.seeds for name in ("paper-mono-a1.1", "paper-mono-a1.1-mesh")]
    if args.json:
        print(json.dumps(rows, indent=1))
        return
    print(f"{'seed':>4}  {'planes L, m':>11}  {'mesh L, m':>9}  {'mesh - planes, mm':>17}  "
          f"{'planes p-steps/s':>16}  {'mesh p-steps/s':>14}")
    for seed in args.seeds:
        planes, mesh = (next(r for r in rows if r["seed"] == seed and r["preset"] == n)
                        for n in ("paper-mono-a1.1", "paper-mono-a1.1-mesh"))
        print(f"{seed:>4}  {planes['runout_m']:>11.4f}  {mesh['runout_m']:>9.4f}  "
              f"{1e3 * (mesh['runout_m'] - planes['runout_m']):>17.1f}  {planes['particle_steps_per_s']:>16.3g}  "
              f"{mesh['particle_steps_per_s']:>14.3g}")
    for name in ("paper-mono-a1.1", "paper-mono-a1.1-mesh"):
        values = [r["runout_m"] for r in rows if r["preset"] == name]
        spread = np.std(values, ddof=1) if len(values) > 1 else float("nan")
        print(f"{name}: L = {np.mean(values):.4f} +- {spread:.4f} m (mean +- seed spread over {len(values)} seeds)")


if __name__ == "__main__":
    main()
