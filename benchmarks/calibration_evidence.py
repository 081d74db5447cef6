"""Evidence for docs/calibration.md (issue 12 §4): calibrations against synthetic truth.

A "measurement" is one run of the small scene below at known coefficients and a seed the
calibration never uses (90000 + case), plus Gaussian measurement noise of the stated sigma
(seeded). Every calibration then runs through `runout.calibration.local.calibrate_locally`,
exactly as `runout calibrate` does, into OUT/<case>/.

    python benchmarks/calibration_evidence.py one --out OUT [--budgets 12 20] [--jobs 2]
    python benchmarks/calibration_evidence.py two --out OUT [--budget 36] [--jobs 2]
    python benchmarks/calibration_evidence.py three --out OUT [--budget 36] [--jobs 2]
    python benchmarks/calibration_evidence.py table --out OUT      # the markdown tables

`one`: mu_r alone, 4 truths x the budgets; `two`: (mu_t, mu_r) with run-out alone, run-out +
deposit height at the back wall, run-out + final profile; `three`: (mu_t, mu_r, mu_o) with
run-out + final profile (the cost of a third parameter). A finished case is not run again.
Joint calibrations (a heap angle plus a column run-out, issue 28 §3) are in
benchmarks/calibration_joint_evidence.py, which reuses `truth_observables` and `measurements`.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from api_schemas import get_preset  # noqa: E402
from api_schemas.calibration import CalibrationRequest  # noqa: E402
from api_schemas.paths import with_values  # noqa: E402
from api_schemas.request import SimulationRequest  # noqa: E402
from runout.calibration.local import calibrate_locally, run_requests  # noqa: E402
from runout.calibration.observables import extract, profile_at  # noqa: E402

MU_R = "scene.contact.rolling.friction"
MU_T = "scene.contact.tangential.friction"

#: 150 spheres of 8 mm in a 30 mm wide channel, reservoir 40 mm: a settled column of
#: H ~ 72 mm, a ~ 1.8; about 3-15 s a run on this 2-core machine. The seed presets' contact
#: law, with mu_t = 0.3.
def _scene() -> dict:
    body = get_preset("paper-mono-a1.1").as_json()
    body["scene"]["channel"] = {"length_m": 0.3, "width_m": 0.03, "height_m": 0.15, "reservoir_length_m": 0.04}
    body["scene"]["particles"] = {"psd": {"kind": "monodisperse", "radius_m": 0.004}, "count": 150}
    body["scene"]["contact"]["tangential"]["friction"] = 0.3
    body["run"].update(end_time_s=0.8, settling={"min_time_s": 0.1, "max_time_s": 1.0})
    body["outputs"] = ["runout", "profiles"]
    return body


SCENE = _scene()
SIGMA_M = 0.003  # stated measurement uncertainty of run-out, deposit height and each profile height
PROFILE_Y_M = [0.01, 0.03, 0.05, 0.07, 0.09, 0.11, 0.13]
ONE_TRUTHS = [0.02, 0.05, 0.09, 0.14]
TWO_TRUTH = {MU_T: 0.25, MU_R: 0.06}
TWO_SETS = {"runout": ["runout_m"], "runout+height": ["runout_m", "deposit_height_at_back_wall_m"],
            "runout+profile": ["runout_m", "final_profile"]}


def truth_observables(values: dict, seed: int, jobs: int, scene: dict | None = None) -> dict:
    """The observables of one run of `scene` (default SCENE) at `values` and `seed`."""
    body = with_values(copy.deepcopy(SCENE if scene is None else scene), values)
    body["run"]["seed"] = seed
    (outcome,) = run_requests([SimulationRequest.model_validate(body)], jobs)
    return extract(outcome["summary"])


def measurements(observed: dict, which: list[str], seed: int, sigma: float = SIGMA_M) -> list[dict]:
    """The observed values plus Gaussian noise of the stated `sigma` (seeded by `seed`)."""
    rng = np.random.default_rng(seed)
    out = []
    for name in which:
        if name == "final_profile":
            heights = profile_at(observed["final_profile"], PROFILE_Y_M)
            out.append({"observable": name, "y_m": PROFILE_Y_M, "sigma": sigma,
                        "height_m": [max(h + sigma * rng.standard_normal(), 0.0) for h in heights]})
        else:
            out.append({"observable": name, "value": observed[name] + sigma * rng.standard_normal(),
                        "sigma": sigma})
    return out


def run_case(out: Path, name: str, truth: dict, parameters: list[dict], which: list[str], budget: int,
             seed: int, jobs: int) -> dict:
    folder = out / name
    if (folder / "case.json").exists():
        return json.loads((folder / "case.json").read_text())
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    observed = truth_observables(truth, seed, jobs)
    spec = CalibrationRequest.model_validate({"scene": SCENE, "parameters": parameters,
                                              "measurements": measurements(observed, which, seed),
                                              "budget": {"max_runs": budget}})
    (folder / "spec.in.json").write_text(json.dumps(spec.model_dump(mode="json"), indent=2))
    result = calibrate_locally(spec, folder, jobs, log=lambda t: print(f"[{name}] {t}", file=sys.stderr, flush=True))
    case = {"name": name, "truth": truth, "truth_seed": seed, "observables": which, "budget": budget,
            "truth_observed": {k: v for k, v in observed.items() if k != "final_profile"},
            "parameters": result["parameters"], "correlation": result["correlation"],
            "runs": result["cost"]["runs"], "rounds": result["rounds"], "stop_reason": result["stop_reason"],
            "run_wall_s": result["cost"]["wall_time_s"], "elapsed_s": time.perf_counter() - t0,
            "surrogate": result["surrogate"], "warnings": result["warnings"],
            "confirmation": result["confirmation"]}
    (folder / "case.json").write_text(json.dumps(case, indent=2))
    return case


def cmd_one(args) -> None:
    for budget in args.budgets:
        for i, mu in enumerate(ONE_TRUTHS):
            run_case(args.out, f"one-mu_r{mu:g}-b{budget}", {MU_R: mu},
                     [{"path": MU_R, "min": 0.005, "max": 0.2, "scale": "log"}], ["runout_m"], budget,
                     90000 + i, args.jobs)


def cmd_two(args) -> None:
    for name, which in TWO_SETS.items():
        run_case(args.out, f"two-{name}-b{args.budget}", TWO_TRUTH,
                 [{"path": MU_T, "min": 0.1, "max": 0.6}, {"path": MU_R, "min": 0.005, "max": 0.2, "scale": "log"}],
                 which, args.budget, 90100, args.jobs)


def region_fractions(folder: Path) -> tuple[float, float]:
    """The fractions of the prior's square in the 95 % and 68 % highest-posterior regions
    (the final stage refitted from calibration.json's runs: the same numbers)."""
    from runout.calibration.inference import fit_stage

    spec = CalibrationRequest.model_validate(json.loads((folder / "spec.json").read_text()))
    stage = fit_stage(spec, json.loads((folder / "calibration.json").read_text())["runs"])
    mass = np.cumsum(np.sort(stage.grid_p.ravel())[::-1])
    return tuple(float((np.searchsorted(mass, m) + 1) / mass.size) for m in (0.95, 0.68))


def cmd_three(args) -> None:
    mu_o = "scene.contact.torsion.friction"
    run_case(args.out, f"three-runout-profile-b{args.budget}", {**TWO_TRUTH, mu_o: 0.05},
             [{"path": MU_T, "min": 0.1, "max": 0.6}, {"path": MU_R, "min": 0.005, "max": 0.2, "scale": "log"},
              {"path": mu_o, "min": 0.005, "max": 0.2, "scale": "log"}],
             ["runout_m", "final_profile"], args.budget, 90200, args.jobs)


def cmd_table(args) -> None:
    cases = [json.loads(p.read_text()) for p in sorted(args.out.glob("*/case.json"))]
    print("| case | truth | estimate | 68 % interval | 95 % interval | in 95 % | runs | rounds | stop | "
          "run wall [s] | elapsed [s] |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for c in cases:
        for p in c["parameters"]:
            t = c["truth"][p["path"]]
            inside = p["interval_95"][0] <= t <= p["interval_95"][1]
            short = p["path"].split(".")[-2]
            print(f"| {c['name']} | {short} {t:g} | {p['estimate']:.3g} | [{p['interval_68'][0]:.3g}, "
                  f"{p['interval_68'][1]:.3g}] | [{p['interval_95'][0]:.3g}, {p['interval_95'][1]:.3g}] | "
                  f"{'yes' if inside else 'no'} | {c['runs']} | {c['rounds']} | {c['stop_reason']} | "
                  f"{c['run_wall_s']:.0f} | {c['elapsed_s']:.0f} |")
    print()
    print("| case | 95 % region / prior | 68 % region / prior | correlation | measurements' z |")
    print("|---|---|---|---|---|")
    for c in cases:
        if len(c["parameters"]) == 2:
            a95, a68 = region_fractions(args.out / c["name"])
            cal = json.loads((args.out / c["name"] / "calibration.json").read_text())
            z = ", ".join(f"{m['observable']} {np.max(np.abs(m['z'])):.1f}" for m in cal["measurements"])
            print(f"| {c['name']} | {a95:.2f} | {a68:.2f} | {c['correlation'][0]['coefficient']:+.2f} | {z} |")
    print()
    for c in cases:
        for k in c["correlation"]:
            print(f"- {c['name']}: correlation {k['coefficient']:+.2f}{' (ridge)' if k['ridge'] else ''}")
        for w in c["warnings"]:
            print(f"  - {c['name']}: {w}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    one = sub.add_parser("one")
    one.add_argument("--budgets", type=int, nargs="+", default=[12, 20])
    two = sub.add_parser("two")
    two.add_argument("--budget", type=int, default=36)
    three = sub.add_parser("three")
    three.add_argument("--budget", type=int, default=36)
    table = sub.add_parser("table")
    for p in (one, two, three, table):
        p.add_argument("--out", type=Path, required=True)
        p.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    {"one": cmd_one, "two": cmd_two, "three": cmd_three, "table": cmd_table}[args.what](args)


if __name__ == "__main__":
    main()
