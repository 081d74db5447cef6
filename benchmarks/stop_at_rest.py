"""The stop at rest: how the criterion was chosen, and what it changes. Four presets x seeds.

    python benchmarks/stop_at_rest.py candidates --seeds 1 2 3 --jobs 2
    python benchmarks/stop_at_rest.py table --seeds 1 2 3 --jobs 2 --json stop_at_rest.json

`candidates` runs each preset for the full 2.5 s and records, every 0.01 s, the kinetic
energy ratio K / (M g d_mean) of three candidate bulks (the connected mass, the grains
within L, all grains), L (95 % of the mass) and the connected front. It then replays
candidate criteria on those series (engine.rest.evaluate, the engine's own decision) and
tabulates when each would stop and how far L and the front still moved after that.

`table` runs each preset and seed twice, with run.stop_at_rest true (the default
criterion, run.rest) and false (to run.end_time_s = 2.5 s), and tabulates when the first
stopped, the steps it saved, and how much L, the front and the peak velocities differ.
The two runs take the same steps up to the stop, so each difference is what the deposit
did after the stop. It checks the bound of docs/accuracy.md: |L_stop - L_full| <= 1 mm
and <= 10 % of the seed spread of L (sample std over the seeds of the full runs).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from concurrent.futures import ProcessPoolExecutor

PRESETS = ["paper-mono-a1.1", "paper-poly-a1.1", "paper-mono-a2.2", "paper-poly-a2.2"]
BOUND_M = 1e-3
BOUND_OF_SPREAD = 0.1


def one_run(name: str, seed: int, stop_at_rest: bool) -> dict:
    """One preset run (run-out and peaks only, no files): the figures the table needs."""
    from api_schemas import SimulationRequest, get_preset
    from runout.pipeline import run_request

    body = get_preset(name).as_json()
    body["run"].update(seed=seed, stop_at_rest=stop_at_rest)
    body["outputs"] = ["runout", "peaks"]
    t0 = time.perf_counter()
    s = run_request(SimulationRequest.model_validate(body), "/tmp/unused", write_files=False)
    r, rest = s["runout"], s["runout"]["rest_criterion"]
    return {"preset": name, "seed": seed, "stop_at_rest": stop_at_rest,
            "stop_reason": r["stop_reason"], "stopped_at_s": r["stopped_at_s"],
            "first_met_at_s": rest["first_met_at_s"], "L_m": r["final_m"], "front_m": r["front_final_m"],
            "peak_vy_m_s": s["peaks"]["vy"]["value_m_s"], "peak_vz_m_s": s["peaks"]["vz"]["value_m_s"],
            "collapse_steps": s["numerics"]["collapse_steps"], "steps": s["numerics"]["steps"],
            "H_m": s["column"]["height_m"], "max_ke_ratio": rest["max_kinetic_energy_ratio"],
            "runout_change_m": rest["runout_change_m"], "front_change_m": rest["front_change_m"],
            "stepping_wall_s": s["cost"]["stepping_wall_time_s"], "wall_s": time.perf_counter() - t0,
            "warnings": s["warnings"]}


def table(rows: list[dict]) -> str:
    """The markdown table of docs/accuracy.md, one line per preset and seed plus the check."""
    lines = ["| preset | seed | stopped at [s] | collapse steps saved | steps saved (with settling) | "
             "L stop [m] | L full [m] | dL [mm] | d front [mm] | d peak v_y [m/s] | d peak v_z [m/s] |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    checks = []
    for name in dict.fromkeys(r["preset"] for r in rows):
        pairs = _pairs(rows, name)
        for stop, full in pairs:
            lines.append(
                f"| {name} | {stop['seed']} | {stop['stopped_at_s']:.2f} | "
                f"{1 - stop['collapse_steps'] / full['collapse_steps']:.0%} | "
                f"{1 - stop['steps'] / full['steps']:.0%} | {stop['L_m']:.4f} | {full['L_m']:.4f} | "
                f"{1e3 * abs(stop['L_m'] - full['L_m']):.2f} | {1e3 * abs(stop['front_m'] - full['front_m']):.2f} | "
                f"{abs(stop['peak_vy_m_s'] - full['peak_vy_m_s']):.3f} | "
                f"{abs(stop['peak_vz_m_s'] - full['peak_vz_m_s']):.3f} |")
        full_l = [full["L_m"] for _, full in pairs]
        spread = statistics.stdev(full_l) if len(full_l) > 1 else None
        worst = max(abs(stop["L_m"] - full["L_m"]) for stop, full in pairs)
        bound = min(BOUND_M, BOUND_OF_SPREAD * spread) if spread is not None else BOUND_M
        checks.append(f"- {name}: largest |dL| = {1e3 * worst:.2f} mm; seed spread of L "
                      f"{'n/a' if spread is None else f'{1e3 * spread:.1f} mm'}; bound "
                      f"{1e3 * bound:.2f} mm: {'holds' if worst <= bound else 'EXCEEDED'}")
    return "\n".join(lines + [""] + checks)


def _pairs(rows: list[dict], name: str) -> list[tuple[dict, dict]]:
    by = {(r["seed"], r["stop_at_rest"]): r for r in rows if r["preset"] == name}
    return [(by[(s, True)], by[(s, False)]) for s in sorted({s for s, _ in by}) if (s, False) in by]


# --- candidates: series of a full run, replayed through the criterion -----------------

BULKS = {"connected": "the connected mass", "within_L": "grains with y + r <= L", "all": "all grains"}


def series(name: str, seed: int) -> dict:
    """Every 0.01 s of a full 2.5 s run: K ratios of the candidate bulks, L and the front."""
    import numpy as np

    from api_schemas import SimulationRequest, get_preset
    from engine.column import Trigger, run_collapse
    from engine.rest import bulk_state
    from runout.pipeline import plan, prepared_column, request_channel

    body = get_preset(name).as_json()
    body["run"]["seed"] = seed
    request = SimulationRequest.model_validate(body)
    column = prepared_column(request, plan(request), seed)
    sim, g = column.sim, request.scene.gravity_m_s2
    d_mean, inertia, rows = 2.0 * float(np.mean(sim.rad)), 0.4 * sim.mass * sim.rad ** 2, []

    def measure(snap):
        b = bulk_state(snap.time_s, snap.position_m, snap.velocity_m_s, snap.angular_velocity_rad_s,
                       snap.radius_m, snap.mass_kg, inertia, mass_fraction=0.95, mean_diameter_m=d_mean,
                       gravity_m_s2=g)
        k = 0.5 * (snap.mass_kg * (snap.velocity_m_s ** 2).sum(1) + inertia * (snap.angular_velocity_rad_s ** 2).sum(1))
        inside = snap.position_m[:, 1] + snap.radius_m <= b.runout_m
        rows.append({"t": b.time_s, "connected": b.kinetic_energy_ratio, "L": b.runout_m, "front": b.front_m,
                     "within_L": k[inside].sum() / (snap.mass_kg[inside].sum() * g * d_mean),
                     "all": k.sum() / (snap.mass_kg.sum() * g * d_mean)})

    run_collapse(column, request_channel(request), request.run.end_time_s, [Trigger(0.01, measure)])
    return {"preset": name, "seed": seed, "H_m": column.height_m, "mean_diameter_m": d_mean,
            "gravity_m_s2": g, "rows": rows}


def replay(run: dict, bulk: str, ratio: float, window_s: float, front: bool) -> int:
    """Index of the first check at which the criterion holds (the last row: never)."""
    import math

    from engine.rest import BulkState, RestCriterion, evaluate

    c = RestCriterion(kinetic_energy_ratio=ratio, window_s=window_s)
    min_time = max(c.min_time_factor * math.sqrt(run["H_m"] / run["gravity_m_s2"]), c.window_s)
    states = [BulkState(r["t"], r[bulk], 1.0, r["L"], r["front"] if front else 0.0) for r in run["rows"]]
    start = 0
    for i, state in enumerate(states):
        while states[start + 1].time_s <= state.time_s - window_s + 1e-9:
            start += 1
        status = evaluate(states[start:i + 1], c, min_time_s=min_time,
                          runout_tolerance_m=c.runout_tolerance_ratio * run["mean_diameter_m"])
        if status.at_rest:
            return i
    return len(states) - 1


def candidates_table(runs: list[dict]) -> str:
    lines = ["| bulk | K ratio | window [s] | front plateau | stop mean [s] | stop range [s] | never | "
             "max dL [mm] | max d front [mm] |", "|---|---|---|---|---|---|---|---|---|"]
    for bulk in BULKS:
        for ratio in (1e-3, 3e-4, 1e-4):
            for window in (0.1, 0.2):
                for front in (False, True):
                    stops, dl, df, never = [], [], [], 0
                    for run in runs:
                        i, rows = replay(run, bulk, ratio, window, front), run["rows"]
                        never += i == len(rows) - 1
                        stops.append(rows[i]["t"])
                        dl.append(1e3 * abs(rows[i]["L"] - rows[-1]["L"]))
                        df.append(1e3 * abs(rows[i]["front"] - rows[-1]["front"]))
                    lines.append(f"| {bulk} | {ratio:g} | {window:g} | {'yes' if front else 'no'} | "
                                 f"{statistics.mean(stops):.2f} | {min(stops):.2f}-{max(stops):.2f} | "
                                 f"{never}/{len(runs)} | {max(dl):.2f} | {max(df):.2f} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=["table", "candidates"])
    ap.add_argument("--presets", nargs="*", default=PRESETS)
    ap.add_argument("--seeds", nargs="*", type=int, default=[1, 2, 3])
    ap.add_argument("--jobs", type=int, default=1, help="runs side by side (processes)")
    ap.add_argument("--json", help="write the raw rows here")
    args = ap.parse_args()
    if args.what == "candidates":
        work = [(name, seed) for name in args.presets for seed in args.seeds]
        with ProcessPoolExecutor(args.jobs) as pool:
            rows = list(pool.map(series, *zip(*work)))
        print(candidates_table(rows))
    else:
        work = [(name, seed, stop) for name in args.presets for seed in args.seeds for stop in (True, False)]
        with ProcessPoolExecutor(args.jobs) as pool:
            rows = list(pool.map(one_run, *zip(*work)))
        for row in rows:
            print(json.dumps({k: v for k, v in row.items() if k != "warnings"}), flush=True)
        print()
        print(table(rows))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
