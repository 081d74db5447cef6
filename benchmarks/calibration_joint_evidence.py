"""Evidence for docs/calibration.md (issue 28 §3): joint calibrations against synthetic truth.

Truths (mu_s, mu_r) are drawn at random (seeded) in the prior box, uniform in each
parameter's prior scale. For each truth the "lab" makes two measurements, each from one run
at the truth with a seed the calibration never uses (91000 + case for the column, 92000 +
case for the heap; the calibrations use seeds from first_seed = 1000 up) plus Gaussian noise
of the stated sigma (seeded), as benchmarks/calibration_evidence.py does (its
`truth_observables` and `measurements`):

- the heap's angle of repose (`angle_of_repose_deg`, sigma 0.5 deg) of HEAP, a small lifted
  cylinder (tests/service/service_support.py `tiny_kind_request("cylinder_lift")` with 800
  grains in a 30 mm tube on a 0.3 m floor: its 200-grain heap is too thin for an angle);
- the column's run-out (`runout_m`, sigma 3 mm) of COLUMN, tests/runout/scenes.py `tiny()`
  (60 grains, a ~ 1.5) run to 0.5 s.

Then per truth, at the same total run budget: (a) `joint`, a calibration on both
experiments, and (b) `runout`, a calibration on the column's run-out alone (both with
min_relative_shrink = 0.001, so that each spends its budget rather than stopping on a round
that moved nothing; the other budget fields at their defaults); each through
`runout.calibration.local.calibrate_locally` (as `runout calibrate` does) into
OUT/truthNN/<which>/, recorded in OUT/truthNN/<which>/case.json. A finished case is not run
again, and an unfinished calibration resumes from its runs.json.

    python benchmarks/calibration_joint_evidence.py run --out OUT [--truths 20] [--budget 48] [--jobs 1]
        [--lab-repeats R] [--equal-cpu] [--only I ...] [--joint-only]
    python benchmarks/calibration_joint_evidence.py table --out OUT      # the markdown tables
    python benchmarks/calibration_joint_evidence.py run --study seed --out OUT --budget 30   # the seed's case
    python benchmarks/calibration_joint_evidence.py table --study seed --out OUT

`--study seed` is the seed's own case instead (the issue's "0.04-0.19 for a true 0.065 with
30 runs"): one unknown, mu_r (prior [0.02, 0.3], log), one truth, mu_r = 0.065 with the
seed's mu_s = 0.5; the column is the preset paper-mono-a1.1 (500 spheres of 2 cm, outputs
`runout`), the heap the preset heap-lift-a1 in a tube of twenty grain radii (R0 = 0.2 m,
2943 grains: a about 1; a ten-radii heap is under three grains high) on a floor of 1.5 m
radius. Sigmas as above. `--study seed-two`: the same scenes with both unknowns (mu_s's prior
as above, mu_r's as `seed`) at drawn truths, the issue's evidence on the seed's scenes.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from calibration_evidence import MU_R, MU_T, measurements, truth_observables  # noqa: E402

from api_schemas.calibration import CalibrationRequest  # noqa: E402
from runout.calibration.local import calibrate_locally  # noqa: E402
from tests.runout.scenes import tiny  # noqa: E402
from tests.service.service_support import tiny_kind_request  # noqa: E402

MU_S = MU_T
PARAMETERS = [{"path": MU_S, "min": 0.2, "max": 0.8, "scale": "linear"},
              {"path": MU_R, "min": 0.05, "max": 0.3, "scale": "log"}]
TRUTH_DRAW_SEED = 28
COLUMN_TRUTH_SEED, HEAP_TRUTH_SEED = 91000, 92000
TEST_SEED_STEP = 10000  # a truth's further lab tests: seeds 101000 + i, 111000 + i, ... (the column's)
RUNOUT = ("runout_m", 0.003)  # observable, measurement sigma
ANGLE = ("angle_of_repose_deg", 0.5)
MIN_RELATIVE_SHRINK = 0.001


def _column() -> dict:
    body = tiny()  # 60 spheres of 4 mm, 30 mm channel, 30 mm reservoir: a ~ 1.5
    body["run"]["end_time_s"] = 0.5
    body["outputs"] = ["runout"]
    return body


def _heap() -> dict:
    body = tiny_kind_request("cylinder_lift", count=800)  # 800 spheres of 3 mm, a ~ 1.8 (the scene's estimate)
    body["scene"]["cylinder"].update(radius_m=0.03, floor_radius_m=0.3)
    return body


COLUMN, HEAP = _column(), _heap()


def _seed_column() -> dict:
    from api_schemas import get_preset

    body = get_preset("paper-mono-a1.1").as_json()
    body["outputs"] = ["runout"]
    return body


def _seed_heap() -> dict:
    from api_schemas import get_preset

    body = get_preset("heap-lift-a1").as_json()
    body["scene"]["cylinder"].update(radius_m=0.2, floor_radius_m=SEED_FLOOR_M)
    body["scene"]["particles"]["count"] = 2943  # a about 1 at twenty radii (docs/scenes.md, "Against Lube")
    return body


#: --study seed: the heap's floor (the default, R0 (1 + 3a) + 10 d = 1.0 m, lost over 5 % of the
#: grains at mu_r <= 0.02) and mu_r's prior
SEED_FLOOR_M = 1.5
SEED_MU_R = {"path": MU_R, "min": 0.02, "max": 0.3, "scale": "log"}


#: --study: (column, heap, parameters, fixed truths or None for drawn ones)
STUDIES = {
    "tiny": lambda: (COLUMN, HEAP, PARAMETERS, None),
    "seed": lambda: (_seed_column(), _seed_heap(), [SEED_MU_R], [{MU_R: 0.065}]),
    "seed-two": lambda: (_seed_column(), _seed_heap(), [PARAMETERS[0], SEED_MU_R], None),
}


def use_study(name: str) -> None:
    """Point the module's scenes, unknowns and truths at study `name` (a script's globals)."""
    global COLUMN, HEAP, PARAMETERS, FIXED_TRUTHS
    COLUMN, HEAP, PARAMETERS, FIXED_TRUTHS = STUDIES[name]()


FIXED_TRUTHS = None


def truths(n: int) -> list[dict]:
    """n truths, uniform in each parameter's prior scale (the first n of one seeded stream);
    a study's fixed truths instead where it has them."""
    if FIXED_TRUTHS is not None:
        return FIXED_TRUTHS[:n]
    rng = np.random.default_rng(TRUTH_DRAW_SEED)
    out = []
    for _ in range(n):
        truth = {}
        for p in PARAMETERS:
            u = rng.uniform()
            truth[p["path"]] = (math.exp(math.log(p["min"]) + u * math.log(p["max"] / p["min"]))
                                if p["scale"] == "log" else p["min"] + u * (p["max"] - p["min"]))
        out.append(truth)
    return out


def _mean_of_tests(truth: dict, seeds: list[int], jobs: int, scene: dict, observable: str) -> dict:
    """The lab's tests at the truth, one run per seed: the first run's observables with
    `observable` replaced by the mean over the runs (None if any run gave none)."""
    runs = [truth_observables(truth, seed, jobs, scene=scene) for seed in seeds]
    values = [r.get(observable) for r in runs]
    return {**runs[0], observable: None if None in values else float(np.mean(values)),
            f"{observable}_tests": values}


def lab(folder: Path, i: int, truth: dict, jobs: int, repeats: int = 1) -> dict:
    """The synthetic measurements of truth i (kept in truth.json: made once): each the mean
    of `repeats` lab tests (seeds base + i + TEST_SEED_STEP k; k = 0 is the one test of a
    study with one), plus the noise of its sigma; a measurement of several tests says so
    (`repeats`)."""
    path = folder / "truth.json"
    if path.exists():
        return json.loads(path.read_text())
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    seeds = {base: [base + i + TEST_SEED_STEP * k for k in range(repeats)]
             for base in (COLUMN_TRUTH_SEED, HEAP_TRUTH_SEED)}
    column = _mean_of_tests(truth, seeds[COLUMN_TRUTH_SEED], jobs, COLUMN, RUNOUT[0])
    heap = _mean_of_tests(truth, seeds[HEAP_TRUTH_SEED], jobs, HEAP, ANGLE[0])
    tests = {"repeats": repeats} if repeats > 1 else {}
    doc = {"case": i, "truth": truth, "column_seed": COLUMN_TRUTH_SEED + i, "heap_seed": HEAP_TRUTH_SEED + i,
           "repeats": repeats, "column_seeds": seeds[COLUMN_TRUTH_SEED], "heap_seeds": seeds[HEAP_TRUTH_SEED],
           "column_observed": {k: v for k, v in column.items() if k != "final_profile"}, "heap_observed": heap,
           "column": [{**m, **tests} for m in measurements(column, [RUNOUT[0]], COLUMN_TRUTH_SEED + i,
                                                           sigma=RUNOUT[1])],
           "heap": ([{**m, **tests} for m in measurements(heap, [ANGLE[0]], HEAP_TRUTH_SEED + i, sigma=ANGLE[1])]
                    if heap.get(ANGLE[0]) is not None else None),
           "elapsed_s": time.perf_counter() - t0}
    path.write_text(json.dumps(doc, indent=2))
    return doc


#: the calibrations of a truth: joint, run-out alone at the joint's runs, and (--equal-cpu)
#: run-out alone at the joint's CPU-seconds of runs
WHICH = ("joint", "runout", "runout_cpu")
LABELS = {"joint": "joint (heap angle + run-out)", "runout": "run-out alone",
          "runout_cpu": "run-out alone, the joint's CPU-s"}


def spec_body(which: str, measured: dict, budget: int, cpu_s: float | None = None) -> dict:
    column = {"name": "column", "scene": COLUMN, "measurements": measured["column"]}
    experiments = [{"name": "heap", "scene": HEAP, "measurements": measured["heap"]}, column] \
        if which == "joint" else [column]
    limits = {"max_runs": budget} if cpu_s is None else {"max_runs": EQUAL_CPU_MAX_RUNS, "max_cpu_s": cpu_s}
    return {"experiments": experiments, "parameters": PARAMETERS,
            "budget": {**limits, "min_relative_shrink": MIN_RELATIVE_SHRINK}}


EQUAL_CPU_MAX_RUNS = 400  # the spec's limit: the CPU-seconds bind first


def run_case(folder: Path, which: str, measured: dict, budget: int, jobs: int, cpu_s: float | None = None) -> dict:
    path = folder / "case.json"
    if path.exists():
        return json.loads(path.read_text())
    spec = CalibrationRequest.model_validate(spec_body(which, measured, budget, cpu_s))
    t0 = time.perf_counter()
    name = f"{folder.parent.name}/{which}"
    result = calibrate_locally(spec, folder, jobs, log=lambda t: print(f"[{name}] {t}", file=sys.stderr, flush=True))
    truth = measured["truth"]
    params = []
    for p in result["parameters"]:
        t = truth[p["path"]]
        params.append({**{k: p[k] for k in ("path", "estimate", "interval_68", "interval_95")}, "truth": t,
                       "in_68": p["interval_68"][0] <= t <= p["interval_68"][1],
                       "in_95": p["interval_95"][0] <= t <= p["interval_95"][1],
                       "width_68": p["interval_68"][1] - p["interval_68"][0],
                       "width_95": p["interval_95"][1] - p["interval_95"][0]})
    case = {"case": measured["case"], "which": which, "truth": truth, "budget": budget, "parameters": params,
            "runs": result["cost"]["runs"], "failed_runs": result["cost"]["failed_runs"],
            "cpu_s": result["cost"]["wall_time_s"], "elapsed_s": time.perf_counter() - t0,
            "runs_per_experiment": {e["name"]: e["runs"] for e in result.get("experiments", [])},
            "cpu_s_per_experiment": {e["name"]: e["wall_time_s"] for e in result.get("experiments", [])},
            "rounds": result["rounds"], "stop_reason": result["stop_reason"],
            "correlation": result["correlation"], "warnings": result["warnings"],
            "measurements": result["measurements"]}
    path.write_text(json.dumps(case, indent=2))
    return case


def cmd_run(args) -> None:
    for i, truth in enumerate(truths(args.truths)):
        if args.only and i not in args.only:
            continue
        folder = args.out / f"truth{i:02d}"
        measured = lab(folder, i, truth, args.jobs, args.lab_repeats)
        if measured["heap"] is None:
            print(f"[truth{i:02d}] the heap at the truth has no angle of repose: left out", file=sys.stderr)
            continue
        joint = run_case(folder / "joint", "joint", measured, args.budget, args.jobs)
        if args.joint_only:
            continue
        run_case(folder / "runout", "runout", measured, args.budget, args.jobs)
        if args.equal_cpu:
            run_case(folder / "runout_cpu", "runout_cpu", measured, args.budget, args.jobs, cpu_s=joint["cpu_s"])


def _cases(out: Path) -> dict[int, dict[str, dict]]:
    cases: dict[int, dict[str, dict]] = {}
    for p in sorted(out.glob("truth*/*/case.json")):
        c = json.loads(p.read_text())
        cases.setdefault(c["case"], {})[c["which"]] = c
    return cases


def _param(case: dict, path: str) -> dict:
    """The case's row for `path`; a parameter the study leaves fixed reads as its truth, known."""
    found = next((p for p in case["parameters"] if p["path"] == path), None)
    if found is not None:
        return found
    t = math.nan
    return {"path": path, "estimate": t, "truth": t, "interval_68": [t, t], "interval_95": [t, t],
            "in_68": True, "in_95": True, "width_68": math.nan, "width_95": math.nan}


def _range(values) -> str:
    return f"{np.median(values):.0f} ({min(values):.0f}-{max(values):.0f})"


def cmd_table(args) -> None:
    cases = _cases(args.out)
    both = {i: c for i, c in cases.items() if {"joint", "runout"} <= c.keys()}
    skipped = [json.loads(p.read_text())["case"] for p in sorted(args.out.glob("truth*/truth.json"))
               if json.loads(p.read_text())["heap"] is None]
    n = len(both)
    print(f"{n} truths with both calibrations" + (f"; left out (no heap angle at the truth): {skipped}"
                                                   if skipped else "") + ".")
    print()
    print("| calibration | truths | mu_s in 95 % | mu_r in 95 % | both in 95 % | mu_s in 68 % | mu_r in 68 % | "
          "median 95 % width mu_s | median 95 % width mu_r | runs, median (range) | run CPU-s, median (range) | "
          "elapsed s, median (range) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for which in WHICH:
        rows = [c[which] for c in both.values() if which in c]
        if not rows:
            continue
        s = [_param(r, MU_S) for r in rows]
        m = [_param(r, MU_R) for r in rows]
        frac = lambda xs, k: f"{sum(x[k] for x in xs)}/{len(xs)} ({sum(x[k] for x in xs) / len(xs):.0%})"
        in_both = sum(a["in_95"] and b["in_95"] for a, b in zip(s, m))
        print(f"| {LABELS[which]} | {len(rows)} | "
              f"{frac(s, 'in_95')} | {frac(m, 'in_95')} | {in_both}/{len(rows)} | {frac(s, 'in_68')} | "
              f"{frac(m, 'in_68')} | {np.median([x['width_95'] for x in s]):.3f} | "
              f"{np.median([x['width_95'] for x in m]):.3f} | {_range([r['runs'] for r in rows])} | "
              f"{_range([r['cpu_s'] for r in rows])} | {_range([r['elapsed_s'] for r in rows])} |")
    if n:
        ratio_r = [_param(c["joint"], MU_R)["width_95"] / _param(c["runout"], MU_R)["width_95"] for c in both.values()]
        ratio_s = [_param(c["joint"], MU_S)["width_95"] / _param(c["runout"], MU_S)["width_95"] for c in both.values()
                   if any(p["path"] == MU_S for p in c["joint"]["parameters"])] or [math.nan]
        print()
        print(f"- 95 % interval width, joint / run-out alone, median over the truths: mu_r "
              f"{np.median(ratio_r):.2f} (range {min(ratio_r):.2f}-{max(ratio_r):.2f}), mu_s "
              f"{np.median(ratio_s):.2f} (range {min(ratio_s):.2f}-{max(ratio_s):.2f}).")
        joint = [c["joint"] for c in both.values()]
        cover = min(sum(_param(c, p)["in_95"] for c in joint) / n for p in (MU_S, MU_R))
        print(f"- Targets (issue 28 §3): joint 95 % coverage >= 85 % for each parameter: "
              f"{'met' if cover >= 0.85 else 'not met'} (lowest {cover:.0%}); mu_r's 95 % interval at most half "
              f"as wide as from run-out alone (median ratio <= 0.5): "
              f"{'met' if np.median(ratio_r) <= 0.5 else 'not met'} ({np.median(ratio_r):.2f}).")
        cpu = [c for c in both.values() if "runout_cpu" in c]
        if cpu:
            ratio_c = [_param(c["joint"], MU_R)["width_95"] / _param(c["runout_cpu"], MU_R)["width_95"] for c in cpu]
            print(f"- At equal CPU-seconds ({len(cpu)} truths): mu_r's 95 % width, joint / run-out alone, median "
                  f"{np.median(ratio_c):.2f} (range {min(ratio_c):.2f}-{max(ratio_c):.2f}); run-out alone then "
                  f"ran {_range([c['runout_cpu']['runs'] for c in cpu])} runs.")
        per_exp = {}
        for c in joint:
            for e, k in c["runs_per_experiment"].items():
                per_exp.setdefault(e, []).append(k)
        print("- Joint runs per experiment, median (range): " + ", ".join(
            f"{e} {_range(v)}" for e, v in per_exp.items()) + ".")
    print()
    print("| truth | mu_s | mu_r | calibration | mu_s estimate [95 %] | in | mu_r estimate [68 %] [95 %] | in | "
          "runs | run CPU-s | stop |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for i, c in sorted(cases.items()):
        for which in WHICH:
            if which not in c:
                continue
            r = c[which]
            s, m = _param(r, MU_S), _param(r, MU_R)
            yes = lambda x: "yes" if x["in_95"] else "**no**"
            print(f"| {i} | {s['truth']:.3f} | {m['truth']:.3f} | {which} | {s['estimate']:.3f} "
                  f"[{s['interval_95'][0]:.3f}, {s['interval_95'][1]:.3f}] | {yes(s)} | {m['estimate']:.3f} "
                  f"[{m['interval_68'][0]:.3f}, {m['interval_68'][1]:.3f}] [{m['interval_95'][0]:.3f}, "
                  f"{m['interval_95'][1]:.3f}] | {yes(m)} | {r['runs']} | {r['cpu_s']:.0f} | {r['stop_reason']} |")
    print()
    for i, c in sorted(cases.items()):
        for which, r in sorted(c.items()):
            for w in r["warnings"]:
                print(f"- truth {i} {which}: {w}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    run = sub.add_parser("run")
    run.add_argument("--truths", type=int, default=20)
    run.add_argument("--budget", type=int, default=48)
    run.add_argument("--lab-repeats", type=int, default=1,
                     help="lab tests each measurement is the mean of (the spec's measurement `repeats`)")
    run.add_argument("--equal-cpu", action="store_true",
                     help="also calibrate on the run-out alone with the joint one's CPU-seconds of runs")
    run.add_argument("--only", type=int, nargs="*", default=[], help="these truths' indices only")
    run.add_argument("--joint-only", action="store_true", help="the joint calibration only")
    table = sub.add_parser("table")
    for p in (run, table):
        p.add_argument("--out", type=Path, required=True)
        p.add_argument("--jobs", type=int, default=1)
        p.add_argument("--study", choices=list(STUDIES), default="tiny",
                       help="tiny: 20 drawn truths on two small scenes; seed: the seed's own case (mu_r); "
                            "seed-two: the seed's scenes, both unknowns, drawn truths")
    args = parser.parse_args()
    use_study(args.study)
    {"run": cmd_run, "table": cmd_table}[args.what](args)


if __name__ == "__main__":
    main()
