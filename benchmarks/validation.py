"""Validation against the seed paper: the four presets x several seeds.

    python benchmarks/validation.py --seeds 5 --json docs/validation-data.json

Prints H, aspect ratio and the final run-out L (95% of mass) as mean +- sample std,
next to the seed's values. Only run-out is requested, so no field cost is paid.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

from api_schemas import get_preset
from api_schemas.seed_reference import SEED_CASES
from runout.pipeline import run_request

#: H [m], L [m] from the seed's Section 3 (the one copy: api_schemas/seed_reference.py)
SEED_PAPER = {name: (case.height_m, case.runout_m) for name, case in SEED_CASES.items()}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--presets", nargs="*", default=list(SEED_PAPER))
    ap.add_argument("--json", help="write the raw rows here")
    ap.add_argument("--settling-friction", choices=["scene", "off"], default="scene",
                    help="run.settling.friction for every run")
    args = ap.parse_args()
    rows = []
    for name in args.presets:
        for seed in range(1, args.seeds + 1):
            body = get_preset(name).as_json()
            body["run"]["seed"] = seed
            body["outputs"] = ["runout"]
            body["run"].setdefault("settling", {})["friction"] = args.settling_friction
            req = type(get_preset(name)).model_validate(body)
            t0 = time.perf_counter()
            s = run_request(req, "/tmp/unused", write_files=False)
            rows.append({"preset": name, "seed": seed, "N": s["column"]["particle_count"],
                         "mass_kg": s["column"]["total_mass_kg"], "H_m": s["column"]["height_m"],
                         "aspect": s["column"]["aspect_ratio"], "L_m": s["runout"]["final_m"],
                         "L_at_1s_m": _at(s, 1.0), "front_m": s["runout"]["front_final_m"],
                         "settling_s": s["column"]["settling"]["settling_time_s"],
                         "wall_s": time.perf_counter() - t0,
                         "particle_steps_per_s": s["cost"]["particle_steps_per_s"]})
            print(json.dumps(rows[-1]), flush=True)
    print()
    print("| preset | N | H seed | H ours | a ours | L seed | L ours (t=2.5 s) | L ours (t=1 s) | front |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in args.presets:
        r = [x for x in rows if x["preset"] == name]
        H, L = SEED_PAPER[name]

        def ms(key):
            v = [x[key] for x in r]
            return f"{statistics.mean(v):.3f} ± {statistics.stdev(v):.3f}" if len(v) > 1 else f"{v[0]:.3f}"

        print(f"| {name} | {r[0]['N']} | {H} | {ms('H_m')} | {ms('aspect')} | {L} | {ms('L_m')} | "
              f"{ms('L_at_1s_m')} | {ms('front_m')} |")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


def _at(summary: dict, t: float) -> float:
    times = summary["runout"]["time_s"]
    k = min(range(len(times)), key=lambda i: abs(times[i] - t))
    return summary["runout"]["length_m"][k]


if __name__ == "__main__":
    main()
