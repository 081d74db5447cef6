"""Issue 28 §3, the other way round: calibrate on the heap, predict the channel.

calibration_channel_law.py calibrates mu_r of the seed's grains (`paper-mono-a1.1`: 2 cm
spheres, 2000 kg/m^3, mu_s = 0.5) on the channel law of Lube et al. 2005 and predicts the
heap; this one calibrates the same grains on the axisymmetric law of Lube et al. 2004
(J. Fluid Mech. 508:175: (R_inf - R0)/R0 = 1.24 a below a = 1.7,
engine.verification.correlations.lube_runout_ratio) and predicts the channel:

- **the measurement**: the deposit's edge `edge_radius_m` (what Lube et al. 2004 measure:
  engine.observables.heap.edge_radius_m) of calibration_published_laws.py's `lift-a1`
  heap (tube R0 = 0.2 m, twenty grain radii, 2943 grains, a = A_HEAP, a floor of 15 R0),
  set to R0 (1 + 1.24 a), sigma 0.01 m (ours to state: 4 % of R_inf - R0, as the channel's);
- **the unknown**: mu_r, prior PRIOR (log);
- **the predictions**: the preset's channel filled to a = 1.24 (the preset), 2.4 and 3.8
  (calibration_channel_law.channel_target) at `--samples` posterior draws x 2 seeds, each
  against the channel law L0 (1 + lube_2005(a)) at the runs' measured a, in the three
  measures of the run-out: `front_m` (the connected front: the deposit's extent, what the
  law measures), `runout_m` (95 % of the mass) and `toe_m` (the first empty bin).

    python benchmarks/calibration_heap_law.py --out OUT [--jobs 1] [--budget 16] [--samples 4]
    python benchmarks/calibration_heap_law.py --out OUT --check 0.1 0.3 0.6 [--mu-s 1.0]

`--check` runs the heap once (seed 1) at each mu_r given (and `--mu-s`) and prints its block's
headline observables, the edge's ratio to R0 among them, instead of calibrating.

OUT/calibration (run once, read back after), OUT/<target>/prediction.json, OUT/heap_law.json.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from calibration_channel_law import MU_R, arguments, calibrated_once, channel_target, predicted  # noqa: E402
from calibration_published_laws import check, lift_target  # noqa: E402

from engine.verification.correlations import lube_runout_ratio  # noqa: E402
from runout.sweep import lube_2005  # noqa: E402

R0_M = 0.2
#: the settled column's a in the 2943-grain tube (docs/calibration.md, the Lube 2004 prediction's
#: table: 0.96 at every posterior draw; the confirmation runs report their own)
A_HEAP = 0.96
SIGMA_M = 0.01
MU_S = "scene.contact.tangential.friction"
PRIOR = {"path": MU_R, "min": 0.02, "max": 0.6, "scale": "log"}
TARGETS = {"a1.24": 1.244, "a2.4": 2.4, "a3.8": 3.8}
MEASURES = ("front_m", "runout_m", "toe_m")


def measured_edge_m() -> float:
    return R0_M * (1.0 + float(lube_runout_ratio(A_HEAP)))


def calibrated(out: Path, jobs: int, budget: int) -> dict:
    """mu_r so that the heap's edge meets Lube 2004 at a = A_HEAP (OUT/calibration/calibration.json)."""
    return calibrated_once({
        "scene": lift_target(1.0, R0_M), "parameters": [PRIOR],
        "measurements": [{"observable": "edge_radius_m", "value": measured_edge_m(), "sigma": SIGMA_M}],
        "budget": {"max_runs": budget}}, out / "calibration", jobs)


def comparison(result: dict, l0_m: float) -> dict:
    """Each measure of the run-out, its 95 % interval and parameter share, beside the law at
    the runs' mean a."""
    q = {x["name"]: x for x in result["quantities"]}
    a = q["aspect_ratio"]["mean"]
    law = l0_m * (1.0 + lube_2005(a))
    row = {"aspect_ratio": a, "law_m": law}
    for name in MEASURES:
        x = q[name]
        row[name] = {"mean": x["mean"], "interval_95": x["interval_95"], "parameter_share": x["parameter_share"],
                     "over_law": x["mean"] / law - 1.0}
    row["run_wall_s"] = sum(r["wall_time_s"] or 0 for r in result["runs"])
    return row


def main() -> None:
    parser = arguments(__doc__.splitlines()[0], jobs=1)
    parser.add_argument("--check", nargs="*", type=float, help="one heap run at each of these mu_r")
    parser.add_argument("--mu-s", type=float, help="with --check: this mu_s instead of the preset's 0.5")
    args = parser.parse_args()
    if args.check:
        for mu_r in args.check:
            check(None, {"lift-a1": lift_target(1.0, R0_M)}, args.jobs, mu_r,
                  {MU_S: args.mu_s} if args.mu_s is not None else None)
        return
    t0 = time.perf_counter()
    calibration = calibrated(args.out, args.jobs, args.budget)
    summary = {"measured_edge_m": measured_edge_m(), "a_heap": A_HEAP, "prior": PRIOR,
               "calibration": calibration["parameters"], "confirmation": calibration["confirmation"],
               "cost": calibration["cost"], "calibration_elapsed_s": time.perf_counter() - t0, "targets": {}}
    for name, a in TARGETS.items():
        target = channel_target(a)
        result = predicted(calibration, target, args.out / name, args.samples, args.jobs)
        summary["targets"][name] = {"count": target["scene"]["particles"]["count"],
                                    **comparison(result, target["scene"]["channel"]["reservoir_length_m"])}
        (args.out / "heap_law.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
