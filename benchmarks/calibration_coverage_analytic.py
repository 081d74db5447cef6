"""Does the joint calibration's machinery cover its truths when its model is right? Issue 28's
studies on DEM runs (benchmarks/calibration_joint_evidence.py) found the 95 % intervals
covering and the 68 % ones covering less than 68 % (4 of 10 on the seed's scenes). This
asks the same of analytic forward models that stand in for the two bench tests, with
Gaussian seed scatter, so that every assumption of the likelihood but the surrogate holds:

- truths drawn at random in seed-two's prior box (mu_s 0.2-0.8 linear, mu_r 0.02-0.3 log,
  calibration_joint_evidence.truths), the same draws as that study;
- each measurement the lab's mean of `--lab-repeats` tests at seeds the calibration does
  not use, plus the noise of its sigma (3 mm, 0.5 deg), as there;
- the run-out saturating in mu_r (as the seed's column: it barely moves above 0.1), the
  heap's angle rising with both; the heap costs ten times a column run;
- `--scatter homo`: the angle's seed scatter 1.5 deg everywhere; `hetero`: 0.5 + 10 mu_r
  deg (0.7 at mu_r 0.02, 3.5 at 0.3), as the DEM heap's grows with mu_r (docs/calibration.md,
  "Both unknowns on the seed's scenes"), which the calibration's pooled seed scatter cannot
  follow.

    python benchmarks/calibration_coverage_analytic.py --truths 40 --scatter homo hetero

Prints, per scatter model, how often the 68 % and 95 % intervals held each truth and the
calibrations' median time. No DEM runs: a calibration takes seconds.
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import calibration_joint_evidence as evidence  # noqa: E402
from api_schemas.calibration import CalibrationRequest  # noqa: E402
from runout.calibration.local import calibrate_locally  # noqa: E402

MU_S, MU_R = evidence.MU_S, evidence.MU_R
RUNOUT_SCATTER_M = 0.004
WALL_S = {"heap": 30.0, "column": 3.0}  # a run's cost as the design sees it
EXACT_CHECK_SEED = 12345  # the fresh stream of --exact-check


def runout_m(mu_s, mu_r):
    """Scalars or arrays."""
    return 0.40 + 0.06 * np.exp(-mu_r / 0.04) + 0.05 * (0.5 - mu_s)


def angle_deg(mu_s, mu_r):
    return 8.0 + 25.0 * mu_s * (1.0 - np.exp(-mu_r / 0.1)) + 6.0 * mu_r / 0.3


def angle_scatter_deg(model: str, mu_r):
    return 1.5 if model == "homo" else 0.5 + 10.0 * mu_r


def observe(name: str, values: dict, rng: np.random.Generator, scatter: str) -> dict:
    mu_s, mu_r = values[MU_S], values[MU_R]
    if name == "heap":
        return {"angle_of_repose_deg": float(angle_deg(mu_s, mu_r) + angle_scatter_deg(scatter, mu_r) * rng.standard_normal())}
    return {"runout_m": float(runout_m(mu_s, mu_r) + RUNOUT_SCATTER_M * rng.standard_normal())}


def lab(i: int, truth: dict, repeats: int, scatter: str) -> dict:
    """The measurements of truth i: the mean of `repeats` tests (seeds the design never
    draws) plus the noise of each sigma."""
    rng = np.random.default_rng(900_000 + i)
    out = {}
    for name, (observable, sigma) in (("column", evidence.RUNOUT), ("heap", evidence.ANGLE)):
        tests = [observe(name, truth, rng, scatter)[observable] for _ in range(repeats)]
        value = float(np.mean(tests)) + sigma * rng.standard_normal()
        out[name] = [{"observable": observable, "value": value, "sigma": sigma,
                      **({"repeats": repeats} if repeats > 1 else {})}]
    return out


def in_prior(u0, u1) -> dict:
    """The parameters at unit coordinates (u0, u1) of the prior box, each in its own scale
    (scalars or arrays)."""
    out = {}
    for p, u in zip(evidence.PARAMETERS, (u0, u1)):
        out[p["path"]] = (np.exp(np.log(p["min"]) + np.asarray(u) * np.log(p["max"] / p["min"]))
                          if p["scale"] == "log" else p["min"] + np.asarray(u) * (p["max"] - p["min"]))
    return out


def exact_posterior(measured: dict, scatter: str, repeats: int, n: int = 241) -> dict:
    """The exact posterior's 16/50/84 and 2.5/97.5 % quantiles of each parameter on a grid
    in the prior's unit cube (uniform prior; the likelihood's variance the lab mean's seed
    scatter / repeats plus sigma^2, the angle's at each grid point's own mu_r)."""
    u = (np.arange(n) + 0.5) / n
    axes = in_prior(u, u)
    ms, mr = axes[MU_S], axes[MU_R]
    S, R = np.meshgrid(ms, mr, indexing="ij")
    logp = np.zeros_like(S)
    for name, model, spread in (("column", runout_m, RUNOUT_SCATTER_M), ("heap", angle_deg, angle_scatter_deg(scatter, R))):
        (m,) = measured[name]
        var = spread ** 2 / repeats + m["sigma"] ** 2
        logp += -0.5 * (m["value"] - model(S, R)) ** 2 / var - 0.5 * np.log(var)
    p = np.exp(logp - logp.max())
    p /= p.sum()
    out = {}
    for path, axis, marginal in ((MU_S, ms, p.sum(axis=1)), (MU_R, mr, p.sum(axis=0))):
        cdf = np.cumsum(marginal) - 0.5 * marginal
        out[path] = np.interp([0.16, 0.5, 0.84, 0.025, 0.975], cdf, axis)
    return out


def evaluator(spec: CalibrationRequest, scatter: str):
    names = [e.name for e in spec.experiment_list()]

    def evaluate(items):
        done = []
        for item in items:
            name = names[item.get("experiment", 0)]
            rng = np.random.default_rng(item["seed"])
            done.append({**item, "observables": observe(name, item["values"], rng, scatter),
                         "wall_time_s": WALL_S[name]})
        return done

    return evaluate


def calibrate(i: int, truth: dict, args, scatter: str) -> dict:
    measured = lab(i, truth, args.lab_repeats, scatter)
    spec = CalibrationRequest.model_validate(evidence.spec_body("joint", measured, args.budget))
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        result = calibrate_locally(spec, Path(folder), 1, evaluate=evaluator(spec, scatter), log=None)
    exact = exact_posterior(measured, scatter, args.lab_repeats)
    rows = {}
    for p in result["parameters"]:
        t = truth[p["path"]]
        lo68, med, hi68, lo95, hi95 = exact[p["path"]]
        log = p["path"] == MU_R  # shifts in the prior's scale
        f = math.log if log else (lambda x: x)
        half = 0.5 * (f(hi68) - f(lo68))
        rows[p["path"]] = {"in_68": p["interval_68"][0] <= t <= p["interval_68"][1],
                           "in_95": p["interval_95"][0] <= t <= p["interval_95"][1],
                           "exact_in_68": lo68 <= t <= hi68, "exact_in_95": lo95 <= t <= hi95,
                           # the calibration's median and 68 % half-width against the exact ones, in exact half-widths
                           "shift": (f(p["estimate"]) - f(med)) / half,
                           "width": 0.5 * (f(p["interval_68"][1]) - f(p["interval_68"][0])) / half}
    return {"rows": rows, "elapsed_s": time.perf_counter() - t0}


def exact_check(n: int, scatters: list[str], repeats: int) -> None:
    """The exact posterior's coverage at n truths of another stream than the study's: what
    coverage the study's truths would show by chance alone."""
    rng = np.random.default_rng(EXACT_CHECK_SEED)
    for scatter in scatters:
        hits = {MU_S: [0, 0], MU_R: [0, 0]}
        for i in range(n):
            truth = {path: float(v) for path, v in in_prior(*rng.uniform(size=2)).items()}
            exact = exact_posterior(lab(EXACT_CHECK_SEED + i, truth, repeats, scatter), scatter, repeats)
            for path, h in hits.items():
                lo68, _, hi68, lo95, hi95 = exact[path]
                h[0] += lo68 <= truth[path] <= hi68
                h[1] += lo95 <= truth[path] <= hi95
        print(f"[{scatter}] exact posterior at {n} fresh truths: mu_s in 68 % {hits[MU_S][0] / n:.3f}, in 95 % "
              f"{hits[MU_S][1] / n:.3f}; mu_r in 68 % {hits[MU_R][0] / n:.3f}, in 95 % {hits[MU_R][1] / n:.3f}")



def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--truths", type=int, default=40)
    ap.add_argument("--budget", type=int, default=48)
    ap.add_argument("--lab-repeats", type=int, default=4)
    ap.add_argument("--scatter", nargs="+", choices=("homo", "hetero"), default=["homo", "hetero"])
    ap.add_argument("--exact-check", type=int, metavar="N",
                    help="only the exact posterior's coverage, at N truths of a fresh stream (no calibration)")
    args = ap.parse_args(argv)
    evidence.use_study("tiny")
    evidence.PARAMETERS = [evidence.PARAMETERS[0], evidence.SEED_MU_R]  # seed-two's prior box
    if args.exact_check:
        return exact_check(args.exact_check, args.scatter, args.lab_repeats)
    truths = evidence.truths(args.truths)
    print("| scatter | truths | mu_s in 68 % | mu_r in 68 % | mu_s in 95 % | mu_r in 95 % | exact: mu_s in 68 % | "
          "mu_r in 68 % | mu_s in 95 % | mu_r in 95 % | |shift| mu_s, mu_r | width mu_s, mu_r | median s a calibration |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for scatter in args.scatter:
        cases = []
        for i, truth in enumerate(truths):
            cases.append(calibrate(i, truth, args, scatter))
            print(f"  [{scatter}] truth {i}: {cases[-1]['rows']}", file=sys.stderr, flush=True)
        n = len(cases)

        def count(path, key):
            k = sum(c["rows"][path][key] for c in cases)
            return f"{k}/{n} ({100 * k / n:.0f}%)"

        def median(path, key, f=lambda x: x):
            return f"{np.median([f(c['rows'][path][key]) for c in cases]):.2f}"

        print(f"| {scatter} | {n} | {count(MU_S, 'in_68')} | {count(MU_R, 'in_68')} | {count(MU_S, 'in_95')} | "
              f"{count(MU_R, 'in_95')} | {count(MU_S, 'exact_in_68')} | {count(MU_R, 'exact_in_68')} | "
              f"{count(MU_S, 'exact_in_95')} | {count(MU_R, 'exact_in_95')} | {median(MU_S, 'shift', abs)}, "
              f"{median(MU_R, 'shift', abs)} | {median(MU_S, 'width')}, {median(MU_R, 'width')} | "
              f"{np.median([c['elapsed_s'] for c in cases]):.1f} |", flush=True)


if __name__ == "__main__":
    main()
