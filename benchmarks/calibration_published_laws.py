"""Issue 28 §3: calibrate on one published law, predict the others. The calibration of
calibration_channel_law.py (mu_r of `paper-mono-a1.1` so that its run-out obeys the channel
law of Lube et al. 2005 at a = 1.244) predicts, with the same grains (the preset's spheres,
density and contact law; only the scene changes):

- `lift-a1`, `lift-a2`: the axisymmetric collapse of Lube et al. 2004 (J. Fluid Mech. 508:175),
  a `cylinder_lift` of tube radius R0 at a = H0 / R0 of about 1 and 2: (R_inf - R0)/R0 against
  engine.verification.correlations.lube_runout_ratio at the measured a;
- `hopper`: Beverloo's discharge (Beverloo, Leniger & van de Velde 1961), a flat-bottomed
  `hopper_discharge` with an outlet of D = 7 grain diameters in a silo 2.5 D wide:
  mass_flow_kg_s against W = C rho_b sqrt(g) (D - k d)^(5/2) at C = 0.58, k = 1.5, and the band
  over BEVERLOO_C_RANGE x BEVERLOO_K_RANGE, rho_b the runs' own settled bulk density.

Lajeunesse et al. 2005 is not a target: its constants could not be verified here
(docs/sweeps.md, "Whose law").

    python benchmarks/calibration_published_laws.py --out OUT [--jobs 1] [--check] [--only lift-a1 ...]

The calibration is OUT/calibration (calibration_channel_law.py's, read back if there);
each prediction OUT/<target>/prediction.json (read back if there) with prediction.png (every
observable of the kind's block) and laws.png (the compared ones, the law drawn over them).
`--check` runs each target once at the calibrated mu_r and prints its block's headline
observables instead. The kinds' run blocks are their own presets' (`heap-lift-a1`,
`hopper-flat`: the column's protocol with a longer end time and 0.01 s samples).
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from calibration_channel_law import MU_R, arguments, calibrated, predicted  # noqa: E402

from api_schemas import get_preset  # noqa: E402
from api_schemas import limits as L  # noqa: E402
from api_schemas.request import SimulationRequest  # noqa: E402
from api_schemas.sweep import count_for_lift_aspect_ratio  # noqa: E402
from engine.verification.correlations import (BEVERLOO_C_RANGE, BEVERLOO_K_RANGE,  # noqa: E402
                                              beverloo_mass_flow_kg_s, lube_final_height_ratio,
                                              lube_runout_ratio)

PRESET = "paper-mono-a1.1"
GRAIN_KEYS = ("material", "particles", "contact", "gravity_m_s2")
#: target -> (aspect ratio, tube radius R0 in m): 20 grain radii, 2943 and 6213 grains (the
#: counts of benchmarks/specs/lube_heap_sweep_r20.json), 18-46 s and 60-120 s a run on a shared 2-core host.
LIFTS = {"lift-a1": (1.0, 0.2), "lift-a2": (2.0, 0.2)}
#: The floor's radius over R0: 15 R0 (3 m), not the default R0 (1 + 3 a) + 20 r (1 m at a = 1),
#: off which 5 % of the grains rolled at the posterior's low mu_r (0.025), failing those runs.
FLOOR_RADII = 15.0
OUTLET_DIAMETERS = 7.0  # D / d (at 6, the calibrated grains arched over the outlet)
SILO_OUTLETS = 2.5  # D_s / D
FILL_SILOS = 0.55  # the fill's height over D_s
BEVERLOO_C, BEVERLOO_K = 0.58, 1.5
#: What each target's laws.png shows (the quantities the comparison reads).
COMPARED = {"lift": ("runout_radius_m", "edge_radius_m", "final_height_m", "angle_of_repose_deg", "aspect_ratio"),
            "hopper": ("mass_flow_kg_s", "bulk_density_kg_m3")}


def grains() -> dict:
    """The calibrated material: the preset's spheres, density, contact law and gravity."""
    scene = get_preset(PRESET).as_json()["scene"]
    return {key: scene[key] for key in GRAIN_KEYS}


def _radius_m() -> float:
    return get_preset(PRESET).scene.particles.psd.max_radius_m


def lift_target(aspect_ratio: float, radius_m: float) -> dict:
    """A cylinder_lift of the preset's grains, tube radius radius_m, filled to about aspect_ratio
    (the count as an aspect-ratio sweep sets it, api_schemas.sweep.count_for_lift_aspect_ratio),
    on a floor of FLOOR_RADII x radius_m."""
    body = get_preset("heap-lift-a1").as_json()
    body["scene"] = {**grains(), "kind": "cylinder_lift", "cylinder": {"radius_m": radius_m}}
    scene = SimulationRequest.model_validate(body).scene
    count = count_for_lift_aspect_ratio(scene, aspect_ratio, L.SWEEP_PACKING_FRACTION["scene"])
    body["scene"]["particles"] = {**body["scene"]["particles"], "count": count}
    body["scene"]["cylinder"]["floor_radius_m"] = FLOOR_RADII * radius_m
    return body


def hopper_target(outlet_diameters: float = OUTLET_DIAMETERS, silo_outlets: float = SILO_OUTLETS,
                  fill_silos: float = FILL_SILOS) -> dict:
    """A flat-bottomed hopper_discharge of the preset's grains: outlet D = outlet_diameters d,
    silo D_s = silo_outlets D, filled to about fill_silos D_s (at the sweeps' packing)."""
    d = 2.0 * _radius_m()
    outlet = outlet_diameters * d
    silo = round(silo_outlets * outlet, 4)
    fill = fill_silos * silo
    grain_volume = 4.0 / 3.0 * math.pi * _radius_m() ** 3
    count = int(round(fill * L.SWEEP_PACKING_FRACTION["scene"] * math.pi * 0.25 * silo**2 / grain_volume))
    body = get_preset("hopper-flat").as_json()
    body["scene"] = {**grains(), "kind": "hopper_discharge",
                     "hopper": {"shape": "flat", "diameter_m": silo, "height_m": round(1.5 * fill + 2 * d, 4),
                                "outlet_diameter_m": outlet}}
    body["scene"]["particles"] = {**body["scene"]["particles"], "count": count}
    return body


def targets(only: list[str] | None) -> dict[str, dict]:
    every = {name: lift_target(a, r0) for name, (a, r0) in LIFTS.items()}
    every["hopper"] = hopper_target()
    return {k: v for k, v in every.items() if not only or k in only}


def lift_comparison(result: dict, body: dict) -> dict:
    """(R_inf - R0)/R0 of the 95 %-mass radius, its intervals, and Lube 2004 at the measured a."""
    q = {x["name"]: x for x in result["quantities"]}
    r0 = body["scene"]["cylinder"]["radius_m"]
    runout, a = q["runout_radius_m"], q["aspect_ratio"]["mean"]
    ratio = lambda r: (r - r0) / r0  # noqa: E731
    return {"count": body["scene"]["particles"]["count"], "cylinder_radius_m": r0,
            "aspect_ratio": a, "aspect_ratio_range": [min(_values(result, "aspect_ratio")),
                                                      max(_values(result, "aspect_ratio"))],
            "runout_ratio": ratio(runout["mean"]), "runout_ratio_95": [ratio(v) for v in runout["interval_95"]],
            "runout_ratio_95_parameters": [ratio(v) for v in runout["interval_95_mean"]],
            "parameter_share": runout["parameter_share"], "law_runout_ratio": float(lube_runout_ratio(a)),
            **_edge_ratio(q, ratio),
            "final_height_ratio": q["final_height_m"]["mean"] / r0,
            "final_height_ratio_95": [v / r0 for v in q["final_height_m"]["interval_95"]],
            "law_final_height_ratio_unconfirmed": float(lube_final_height_ratio(a)),
            "angle_of_repose_deg": q.get("angle_of_repose_deg"), "quantities": q}


def _edge_ratio(q: dict, ratio) -> dict:
    """(R_edge - R0)/R0 of the deposit's edge, what Lube et al. 2004 measure, and its 95 %
    interval (none from runs made before the kind reported the edge)."""
    edge = q.get("edge_radius_m")
    if edge is None:
        return {}
    return {"edge_ratio": ratio(edge["mean"]), "edge_ratio_95": [ratio(v) for v in edge["interval_95"]],
            "edge_parameter_share": edge["parameter_share"]}


def hopper_comparison(result: dict, body: dict) -> dict:
    """The predicted mass flow against Beverloo at the runs' own bulk density (mean over runs)."""
    q = {x["name"]: x for x in result["quantities"]}
    h = body["scene"]["hopper"]
    d, g = 2.0 * _radius_m(), abs(body["scene"]["gravity_m_s2"])
    rho = q["bulk_density_kg_m3"]["mean"]
    law = lambda c, k: float(beverloo_mass_flow_kg_s(rho, g, h["outlet_diameter_m"], d, c, k))  # noqa: E731
    corners = [law(c, k) for c in BEVERLOO_C_RANGE for k in BEVERLOO_K_RANGE]
    flow = q["mass_flow_kg_s"]
    return {"count": body["scene"]["particles"]["count"], "outlet_diameter_m": h["outlet_diameter_m"],
            "diameter_m": h["diameter_m"], "bulk_density_kg_m3": rho, "mass_flow_kg_s": flow["mean"],
            "mass_flow_95": flow["interval_95"], "mass_flow_95_parameters": flow["interval_95_mean"],
            "parameter_share": flow["parameter_share"], "beverloo_kg_s": law(BEVERLOO_C, BEVERLOO_K),
            "beverloo_band_kg_s": [min(corners), max(corners)],
            "implied_C_at_k1.5": BEVERLOO_C * flow["mean"] / law(BEVERLOO_C, BEVERLOO_K),
            "arched_runs": [r["index"] for r in result["runs"] if not r.get("error") and _arched(r["quantities"])],
            "quantities": q}


def _arched(quantities: dict) -> bool:
    """A run whose outlet arched: more than half the fill still above it at the end (its
    'steady' flow is then a fit to the first grains out, not a discharge)."""
    residual, fill = quantities.get("residual_mass_kg"), quantities.get("fill_mass_kg")
    return residual is not None and bool(fill) and residual > 0.5 * fill


def _values(result: dict, name: str) -> list[float]:
    return [r["quantities"][name] for r in result["runs"]
            if not r.get("error") and (r.get("quantities") or {}).get(name) is not None]


def laws_plot(path: Path, result: dict, kind: str, references: dict) -> None:
    """The prediction's own figure (runout.calibration.plots.prediction_plot) over the
    compared quantities, each law drawn at its value (and band) on its panel."""
    from runout.calibration.plots import prediction_plot

    keep = [x for x in result["quantities"] if x["name"] in COMPARED[kind]]
    prediction_plot(path, {**result, "quantities": keep}, references=references)


def check(calibration: dict | None, bodies: dict[str, dict], jobs: int, mu_r: float | None = None,
          values: dict | None = None) -> None:
    """One run of each target at the calibrated mu_r (seed 1), or at `mu_r` and the other
    `values` (path -> value) given: does the scene give its observables?"""
    from api_schemas.calibration import PredictionRequest
    from runout.calibration.local import run_requests
    from runout.calibration.prediction import prediction_request

    mu_r = mu_r or next(p["estimate"] for p in calibration["parameters"] if p["path"] == MU_R)
    for name, body in bodies.items():
        request = PredictionRequest.model_validate({"scene": body, "posterior_samples": 2, "seeds_per_sample": 1})
        t0 = time.perf_counter()
        outcome = run_requests([prediction_request(request, {"values": {MU_R: mu_r, **(values or {})}, "seed": 1})],
                               jobs)[0]
        wall = time.perf_counter() - t0
        if "error" in outcome:
            print(json.dumps({name: {"error": outcome["error"], "wall_s": wall}}))
            continue
        s = outcome["summary"]
        block = s.get("heap") or s.get("discharge") or {}
        keys = ("runout_radius_m", "edge_radius_m", "final_height_m", "aspect_ratio", "angle_of_repose_deg", "lube_2004",
                "mass_flow_kg_s", "mass_flow_sigma_kg_s", "bulk_density_kg_m3", "fill_height_m", "fill_mass_kg",
                "time_to_empty_s", "residual_mass_kg", "flow_pattern", "beverloo", "steady_window_s")
        report = {k: block[k] for k in keys if k in block}
        if "profile" in block and block["profile"]["r_m"]:
            report["profile_edge_m"] = max(block["profile"]["r_m"]) + 0.5 * block["profile"]["bin_width_m"]
        report.update(count=body["scene"]["particles"]["count"], mu_r=mu_r, **(values or {}), wall_s=round(wall, 1),
                      particles_lost=s.get("particles_lost"), simulated_s=(s.get("timing") or {}).get("simulated_s"))
        print(json.dumps({name: report}, default=str), flush=True)


def main() -> None:
    parser = arguments(__doc__.splitlines()[0], jobs=1)
    parser.add_argument("--only", nargs="*", help="these targets only (lift-a1, lift-a2, hopper)")
    parser.add_argument("--check", action="store_true", help="one run of each target at the calibrated mu_r")
    parser.add_argument("--mu-r", type=float, help="with --check: this mu_r instead of the estimate")
    args = parser.parse_args()
    calibration = calibrated(args.out, args.jobs, args.budget)
    bodies = targets(args.only)
    if args.check:
        check(calibration, bodies, args.jobs, args.mu_r)
        return
    path = args.out / "published_laws.json"
    summary = json.loads(path.read_text()) if path.exists() else {}
    summary.update(calibration=calibration["parameters"], confirmation=calibration["confirmation"])
    summary.setdefault("targets", {})
    for name, body in bodies.items():
        t0 = time.perf_counter()
        result = predicted(calibration, body, args.out / name, args.samples, args.jobs)
        if name.startswith("lift"):
            row = lift_comparison(result, body)
            r0 = row["cylinder_radius_m"]
            law_r = r0 * (1.0 + row["law_runout_ratio"])
            refs = {"runout_radius_m": (law_r, None, "Lube 2004 at the mean a"),
                    "edge_radius_m": (law_r, None, "Lube 2004 at the mean a (the deposit's edge)")}
            laws_plot(args.out / name / "laws.png", result, "lift", refs)
        else:
            row = hopper_comparison(result, body)
            refs = {"mass_flow_kg_s": (row["beverloo_kg_s"], row["beverloo_band_kg_s"], "Beverloo, C 0.58, k 1.5")}
            laws_plot(args.out / name / "laws.png", result, "hopper", refs)
        row["run_wall_s"] = sum(r["wall_time_s"] or 0 for r in result["runs"])
        row["elapsed_s"] = time.perf_counter() - t0
        summary["targets"][name] = row
        path.write_text(json.dumps(summary, indent=2))
    print(json.dumps({k: {kk: vv for kk, vv in v.items() if kk != "quantities"}
                      for k, v in summary["targets"].items()}, indent=2))


if __name__ == "__main__":
    main()
