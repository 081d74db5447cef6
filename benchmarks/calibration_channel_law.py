"""The experiment of docs/calibration.md (issue 12 §4): calibrate mu_r on the seed's
monodisperse scene (paper-mono-a1.1, a = 1.24) so that its run-out obeys the quasi-2D
channel law of Lube et al. 2005 (Phys. Rev. E 72, 041301), then predict a = 2.4 and a = 3.8
and compare with the law there.

    python benchmarks/calibration_channel_law.py --out OUT [--jobs 2] [--budget 16]

The "measurement" is the law at the settled column of the preset: L = L0 (1 + 1.2 a) with
a = 1.244 (H = 0.1866 m, L0 = 0.15 m), sigma = 0.01 m (our L is the 95 %-mass run-out, the
law's the deposit's extent; 0.01 m is about 4 % of L - L0). The targets are the same scene
with more spheres (count scaled with H) in a taller channel. benchmarks/calibration_published_laws.py
predicts other laws (Lube 2004, Beverloo) from the same calibration (`calibrated`, `predicted`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from api_schemas import get_preset  # noqa: E402
from api_schemas.calibration import CalibrationRequest, PredictionRequest  # noqa: E402
from runout.calibration.local import calibrate_locally, predict_locally  # noqa: E402
from runout.sweep import lube_2005  # noqa: E402

MU_R = "scene.contact.rolling.friction"
A_MEASURED = 1.244
H_PER_SPHERE_M = 0.1866 / 500  # the preset's settled column: H grows with the count
TARGETS = {"a2.4": 2.4, "a3.8": 3.8}


def log(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def calibrated(out: Path, jobs: int, budget: int = 16) -> dict:
    """The calibration of mu_r to the law at a = 1.244 (OUT/calibration/calibration.json,
    run once and read back after)."""
    scene = get_preset("paper-mono-a1.1").as_json()
    scene["outputs"] = ["runout"]
    return calibrated_once({
        "scene": scene, "parameters": [{"path": MU_R, "min": 0.005, "max": 0.3, "scale": "log"}],
        "measurements": [{"observable": "runout_m", "value": measured_runout_m(), "sigma": 0.01}],
        "budget": {"max_runs": budget}}, out / "calibration", jobs)


def calibrated_once(spec: dict, folder: Path, jobs: int) -> dict:
    """The calibration of `spec` (a CalibrationRequest body) into folder, run once:
    folder/calibration.json read back after."""
    if (folder / "calibration.json").exists():
        return json.loads((folder / "calibration.json").read_text())
    return calibrate_locally(CalibrationRequest.model_validate(spec), folder, jobs, log=log)


def measured_runout_m() -> float:
    l0 = get_preset("paper-mono-a1.1").scene.channel.reservoir_length_m
    return l0 * (1.0 + lube_2005(A_MEASURED))


def predicted(calibration: dict, target: dict, folder: Path, samples: int, jobs: int) -> dict:
    """The target (a request body of any scene kind) at `samples` posterior draws x 2 seeds
    (folder/prediction.json, run once and read back after)."""
    if (folder / "prediction.json").exists():
        return json.loads((folder / "prediction.json").read_text())
    request = PredictionRequest.model_validate({"scene": target, "posterior_samples": samples,
                                                "seeds_per_sample": 2})
    return predict_locally(calibration, request, folder, jobs, log=log)


def channel_target(aspect_ratio: float) -> dict:
    """The preset's channel filled to about `aspect_ratio` (the count scaled with H, in a
    channel 0.9 m high)."""
    target = get_preset("paper-mono-a1.1").as_json()
    l0 = target["scene"]["channel"]["reservoir_length_m"]
    target["scene"]["particles"]["count"] = int(round(aspect_ratio * l0 / H_PER_SPHERE_M))
    target["scene"]["channel"]["height_m"] = 0.9
    return target


def arguments(description: str, jobs: int) -> argparse.ArgumentParser:
    """The options of a run from this calibration: its folder, runs at a time, its budget
    and the posterior draws of each prediction."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--jobs", type=int, default=jobs)
    parser.add_argument("--budget", type=int, default=16)
    parser.add_argument("--samples", type=int, default=4)
    return parser


def main() -> None:
    args = arguments(__doc__.splitlines()[0], jobs=2).parse_args()
    l0 = get_preset("paper-mono-a1.1").scene.channel.reservoir_length_m
    calibration = calibrated(args.out, args.jobs, args.budget)
    summary = {"measured_runout_m": measured_runout_m(), "a_measured": A_MEASURED,
               "calibration": calibration["parameters"], "confirmation": calibration["confirmation"],
               "cost": calibration["cost"], "targets": {}}
    for name, a in TARGETS.items():
        target = channel_target(a)
        result = predicted(calibration, target, args.out / name, args.samples, args.jobs)
        q = {x["name"]: x for x in result["quantities"]}
        a_got = q["aspect_ratio"]["mean"]
        law = l0 * (1.0 + lube_2005(a_got))
        summary["targets"][name] = {"count": target["scene"]["particles"]["count"], "aspect_ratio": a_got,
                                    "runout": q["runout_m"], "law_runout_m": law,
                                    "wall_s": sum(r["wall_time_s"] or 0 for r in result["runs"])}
    (args.out / "channel_law.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
