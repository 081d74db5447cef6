"""hopper_discharge against Beverloo's correlation (issue 27 §3): the preset hopper-flat at
several outlet diameters, the steady mass flow rates fitted by W = C rho_b sqrt(g)
(D - k d)^(5/2) (engine.verification.correlations.fit_beverloo), C and k against the
accepted ranges (C about 0.55-0.65, k about 1.3-2.9; their sources in correlations.py).

    python benchmarks/validation_beverloo.py                      # D = 0.10, 0.12, 0.14, 0.16 m
    python benchmarks/validation_beverloo.py --outlets 0.1 0.14 --count 2000
    python benchmarks/validation_beverloo.py --json > beverloo.json
    python benchmarks/validation_beverloo.py --silo-diameter 0.8 --silo-height 0.6 --count 29000 \
        --end-time 3 --outlets 0.12 0.16                          # a silo 5-7 outlets wide

Each outlet is one run of the preset (3000 seed grains, d = 0.02 m, D/d = 5-8) through
runout.pipeline.run_request, printed with its rate, sigma, bulk density and cost.
`--silo-diameter`, `--silo-height` and `--end-time` set scene.hopper.diameter_m,
scene.hopper.height_m and run.end_time_s (a wide silo holds more than a run needs to
empty: the rate is read from the 20-80% window of what left by the end time).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from functools import partial

import numpy as np

from api_schemas.presets import get_preset
from api_schemas.request import SimulationRequest
from engine.verification.correlations import BEVERLOO_C_RANGE, BEVERLOO_K_RANGE, fit_beverloo
from runout.pipeline import run_request


def one_outlet(args, outlet: float) -> dict:
    """One run of the preset at this outlet diameter."""
    body = get_preset("hopper-flat").as_json()
    body["scene"]["hopper"]["outlet_diameter_m"] = outlet
    if args.count is not None:
        body["scene"]["particles"]["count"] = args.count
    for field, value in (("diameter_m", args.silo_diameter), ("height_m", args.silo_height)):
        if value is not None:
            body["scene"]["hopper"][field] = value
    if args.end_time is not None:
        body["run"]["end_time_s"] = args.end_time
    request = SimulationRequest.model_validate(body)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as out:
        summary = run_request(request, out, write_files=False)
    d = summary["discharge"]
    row = {"outlet_m": outlet, "mass_flow_kg_s": d["mass_flow_kg_s"], "sigma_kg_s": d["mass_flow_sigma_kg_s"],
           "bulk_density_kg_m3": d["bulk_density_kg_m3"], "wall_s": time.perf_counter() - t0,
           "steady_window_s": d["steady_window_s"], "discharged_kg": d["discharged_kg"][-1],
           "fill_mass_kg": d.get("fill_mass_kg"), "particles_lost": summary.get("particles_lost"),
           "particle_steps": summary["cost"]["particle_steps"]}
    print(f"D = {outlet:.3f} m: W = {d['mass_flow_kg_s']:.4g} +- {d['mass_flow_sigma_kg_s']:.2g} kg/s, "
          f"rho_b = {d['bulk_density_kg_m3']:.4g} kg/m^3, window {d['steady_window_s']}, "
          f"{row['discharged_kg']:.3g} kg of {row['fill_mass_kg']} left, {row['wall_s']:.0f} s, "
          f"{row['particle_steps']:.3g} particle-steps", flush=True)
    return row


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--outlets", type=float, nargs="+", default=[0.10, 0.12, 0.14, 0.16])
    p.add_argument("--count", type=int, default=None, help="grains (default: the preset's)")
    p.add_argument("--silo-diameter", type=float, default=None, help="scene.hopper.diameter_m, m")
    p.add_argument("--silo-height", type=float, default=None, help="scene.hopper.height_m, m")
    p.add_argument("--end-time", type=float, default=None, help="run.end_time_s, s")
    p.add_argument("--jobs", type=int, default=1, help="outlets run at once, one process each")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(partial(one_outlet, args), args.outlets))
    d_grain = 2.0 * get_preset("hopper-flat").scene.particles.psd.radius_m
    rho_b = float(np.mean([r["bulk_density_kg_m3"] for r in rows]))
    fit = fit_beverloo(np.array([r["outlet_m"] for r in rows]), np.array([r["mass_flow_kg_s"] for r in rows]),
                       rho_b, 9.81, d_grain, geometry="circular")
    print(f"fit: C = {fit.C:.3f} +- {fit.sigma_C:.3f} (accepted {BEVERLOO_C_RANGE}), "
          f"k = {fit.k:.2f} +- {fit.sigma_k:.2f} (accepted {BEVERLOO_K_RANGE}), rho_b = {rho_b:.4g} kg/m^3")
    if args.json:
        print(json.dumps({"rows": rows, "C": fit.C, "C_sigma": fit.sigma_C, "k": fit.k, "k_sigma": fit.sigma_k,
                          "rho_b_kg_m3": rho_b}, indent=2))


if __name__ == "__main__":
    main()
