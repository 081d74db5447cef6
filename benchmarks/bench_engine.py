"""Engine benchmarks: the four presets, feature specialisation, a scale ladder, all cores.

    python benchmarks/bench_engine.py            # full run (a few minutes on 2 cores)
    python benchmarks/bench_engine.py --quick    # smoke mode (well under a minute)
    python benchmarks/bench_engine.py --only ladder --json /tmp/engine.json

Rates are particle-steps per second (N x steps / seconds), from CPU time of this process
(`time.process_time`) and from wall time; ratios are against a baseline measured in the
same run, so that a loaded, shared machine shifts both sides alike. The engine is
single-threaded: a job uses one core, and workers parallelise across jobs. Compilation is
measured separately (a fresh process with an empty RUNOUT_CACHE_DIR, then a second one
loading the cache) and is never part of a rate.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _scenes as S

PRESETS = ["paper-mono-a1.1", "paper-poly-a1.1", "paper-mono-a2.2", "paper-poly-a2.2"]

# Timed in a child process: kernel load + first steps of a tiny scene (forces compilation).
_COMPILE_PROBE = """
import time, numpy as np
t0 = time.perf_counter()
from engine.contact_law import seed_table1_law
from engine.simulation import Simulation
from engine.walls import channel_walls
t1 = time.perf_counter()
pos = np.array([[0.02, 0.02, 0.0101], [0.02, 0.02, 0.031]])
sim = Simulation(pos, np.full(2, 0.01), 2000.0, seed_table1_law(), channel_walls(0.04, 0.04, None), 1e-5)
sim.step(2)
print(t1 - t0, time.perf_counter() - t1)
"""


def table(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def fmt_rate(x: float) -> str:
    return f"{x:.3g}"


# --- a. presets through the product path ---------------------------------------------


def preset_request(name: str, quick: bool):
    from api_schemas import get_preset

    body = get_preset(name).as_json()
    body["outputs"] = ["runout"]
    if quick:
        body["run"]["end_time_s"] = 0.05
        body["run"]["output_interval_s"] = 0.01
        body["run"]["settling"] = {**body["run"].get("settling", {}), "min_time_s": 0.02,
                                   "max_time_s": 0.05}
    return type(get_preset(name)).model_validate(body)


def bench_presets(quick: bool) -> list[dict]:
    """Each preset once; the settling/collapse split is read at the release.

    runout.pipeline calls engine.column.run_collapse right after settling; wrapping it
    records the stepping wall time the Simulation has accumulated by then (settling only).
    """
    from runout import pipeline

    original = pipeline.run_collapse
    at_release: dict = {}

    def timed_collapse(column, *a, **kw):
        at_release["settling_wall_s"] = column.sim.stepping_wall_s
        return original(column, *a, **kw)

    rows = []
    pipeline.run_collapse = timed_collapse
    try:
        for name in PRESETS[:2] if quick else PRESETS:
            rows.append(_one_preset(name, quick, pipeline.run_request, at_release))
    finally:
        pipeline.run_collapse = original
    base = rows[0]["stepping_rate"]
    print(table(
        ["preset", "N", "dt [s]", "settling sim [s]", "settling steps", "settling wall [s]",
         "collapse steps", "collapse wall [s]", "particle-steps/s settling", "collapse",
         "overall", f"ratio to {rows[0]['preset']}", "request wall [s]", "request CPU [s]",
         "particle-steps/CPU-s (whole request)", "kernel load [s]"],
        [[r["preset"], r["N"], f"{r['dt_s']:.3g}", f"{r['settling_s']:.3f}", r["settling_steps"],
          f"{r['settling_wall_s']:.2f}", r["collapse_steps"], f"{r['collapse_wall_s']:.2f}",
          fmt_rate(r["settling_rate"]), fmt_rate(r["collapse_rate"]), fmt_rate(r["stepping_rate"]),
          f"{r['stepping_rate'] / base:.2f}", f"{r['request_wall_s']:.2f}",
          f"{r['request_cpu_s']:.2f}", fmt_rate(r["request_cpu_rate"]),
          f"{r['compile_or_load_s']:.3f}"] for r in rows]))
    return rows


def _one_preset(name: str, quick: bool, run_request, at_release: dict) -> dict:
    request = preset_request(name, quick)
    c0 = time.process_time()
    s = run_request(request, Path(tempfile.gettempdir()), write_files=False)
    cpu = time.process_time() - c0
    n = s["column"]["particle_count"]
    num, cost = s["numerics"], s["cost"]
    settle_wall = at_release["settling_wall_s"]
    collapse_wall = cost["stepping_wall_time_s"] - settle_wall
    row = {
        "preset": name, "N": n, "dt_s": num["dt_s"], "kernel": num["kernel_variant"],
        "settling_s": s["column"]["settling"]["settling_time_s"],
        "settling_steps": num["settling_steps"], "collapse_steps": num["collapse_steps"],
        "settling_wall_s": settle_wall, "collapse_wall_s": collapse_wall,
        "settling_rate": S.rate(n, num["settling_steps"], settle_wall),
        "collapse_rate": S.rate(n, num["collapse_steps"], collapse_wall),
        "stepping_rate": cost["particle_steps_per_s"],
        "request_wall_s": cost["wall_time_s"], "request_cpu_s": cpu,
        "request_cpu_rate": S.rate(n, num["settling_steps"] + num["collapse_steps"], cpu),
        "compile_or_load_s": cost["compile_time_s"], "rebuilds": num["neighbour_rebuilds"],
        "runout_m": s["runout"]["final_m"],
    }
    print(f"  {name}: N={n} settle {settle_wall:.1f} s wall, collapse {collapse_wall:.1f} s wall, "
          f"{fmt_rate(row['stepping_rate'])} particle-steps/s", flush=True)
    return row


def bench_compile() -> dict:
    """Cold compile (empty kernel cache) vs cached load, each in a fresh process."""
    env = dict(os.environ)
    repo = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory() as cache:
        env["RUNOUT_CACHE_DIR"] = cache
        out = {}
        for label in ("cold", "cached"):
            w0 = time.perf_counter()
            res = subprocess.run([sys.executable, "-c", _COMPILE_PROBE], env=env, cwd=repo,
                                 capture_output=True, text=True, check=True)
            imports_s, kernel_s = map(float, res.stdout.split())
            out[label] = {"engine_import_s": imports_s, "kernel_compile_or_load_s": kernel_s,
                          "process_wall_s": time.perf_counter() - w0}
    print(table(["kernel cache", "engine import [s]", "kernel compile/load + 2 steps [s]",
                 "whole process [s]"],
                [[k, f"{v['engine_import_s']:.2f}", f"{v['kernel_compile_or_load_s']:.2f}",
                  f"{v['process_wall_s']:.2f}"] for k, v in out.items()]))
    return out


# --- b. feature specialisation -------------------------------------------------------


def bench_features(n: int, steps: int, repeats: int) -> list[dict]:
    packing = S.settled_box(n)
    rows = []
    for variant in ("full", "sliding", "normal", "hertz", "hertz_type_a"):
        sim = S.box_simulation(packing, S.law_variant(variant))
        contacts = S.contacts_per_particle(sim)
        sim.step(20)  # loads the variant; first steps excluded
        best_cpu, best_wall = min(S.timed_steps(sim, steps)[::-1] for _ in range(repeats))
        rows.append({"law": variant, "kernel": sim.features.tag, "N": n, "steps": steps,
                     "contacts_per_particle": contacts, "cpu_s": best_cpu, "wall_s": best_wall,
                     "rate_cpu": S.rate(n, steps, best_cpu), "rate_wall": S.rate(n, steps, best_wall),
                     "rebuilds": sim.rebuilds})
    base = rows[0]["rate_cpu"]
    for r in rows:
        r["ratio_to_full"] = r["rate_cpu"] / base
    print(table(["law", "kernel", "N", "steps (best of %d)" % repeats, "contacts/particle",
                 "particle-steps/CPU-s", "particle-steps/wall-s", "ratio to full", "rebuilds"],
                [[r["law"], r["kernel"], r["N"], r["steps"], f"{r['contacts_per_particle']:.2f}",
                  fmt_rate(r["rate_cpu"]), fmt_rate(r["rate_wall"]), f"{r['ratio_to_full']:.2f}",
                  r["rebuilds"]] for r in rows]))
    ok = rows[2]["rate_cpu"] > rows[1]["rate_cpu"] > rows[0]["rate_cpu"]
    print(f"  frictionless > sliding only > full: {'yes' if ok else 'NO'}")
    print(f"  Hertz-Mindlin (the same modes as full) / full: {rows[3]['ratio_to_full']:.2f}")
    print(f"  Hertz-Mindlin with the type-A rolling torque / with the rolling spring: "
          f"{rows[4]['rate_cpu'] / rows[3]['rate_cpu']:.2f}")
    return rows


# --- c. scale ladder -----------------------------------------------------------------


def ladder_steps(n: int, particle_steps: float) -> int:
    return max(20, int(particle_steps / n))


def bench_ladder(sizes: list[int], particle_steps: float, repeats: int) -> list[dict]:
    rows = []
    for n in sizes:
        packing = S.settled_box(n)
        rss0 = S.rss_bytes()
        sim = S.box_simulation(packing, S.law_variant("full"))
        sim.step(5)
        rss1 = S.rss_bytes()
        steps = ladder_steps(n, particle_steps)
        cpu, wall = min(S.timed_steps(sim, steps)[::-1] for _ in range(repeats))
        rows.append({"N": n, "steps": steps, "box_m": packing.side_m,
                     "contacts_per_particle": S.contacts_per_particle(sim),
                     "cpu_s": cpu, "wall_s": wall, "rate_cpu": S.rate(n, steps, cpu),
                     "rate_wall": S.rate(n, steps, wall), "rebuilds": sim.rebuilds,
                     "array_bytes_per_particle": S.array_bytes(sim) / n,
                     "rss_delta_bytes_per_particle": (rss1 - rss0) / n,
                     "settle_wall_s": packing.settle_wall_s})
        print(f"  N={n}: {steps} steps, {fmt_rate(rows[-1]['rate_cpu'])} particle-steps/CPU-s",
              flush=True)
        del sim
    base = rows[0]["rate_cpu"]
    print(table(["N", "box side [m]", f"steps (best of {repeats})", "contacts/particle", "CPU [s]", "wall [s]",
                 "particle-steps/CPU-s", "particle-steps/wall-s", f"ratio to N={rows[0]['N']}",
                 "rebuilds", "array bytes/particle", "RSS delta bytes/particle"],
                [[r["N"], f"{r['box_m']:.3f}", r["steps"], f"{r['contacts_per_particle']:.2f}",
                  f"{r['cpu_s']:.2f}", f"{r['wall_s']:.2f}", fmt_rate(r["rate_cpu"]),
                  fmt_rate(r["rate_wall"]), f"{r['rate_cpu'] / base:.2f}", r["rebuilds"],
                  f"{r['array_bytes_per_particle']:.0f}", f"{r['rss_delta_bytes_per_particle']:.0f}"]
                 for r in rows]))
    return rows


def _stepping_job(args) -> tuple[float, float]:
    """One independent job in its own process: (wall s, CPU s) of stepping a box packing."""
    n, steps, start_at = args
    sim = S.box_simulation(S.settled_box(n, log=lambda *a: None), S.law_variant("full"))
    sim.step(max(5, steps // 4))  # touch every buffer once (first-touch page faults) before timing
    while time.time() < start_at:  # start together, after every process has compiled/loaded
        time.sleep(0.001)
    return S.timed_steps(sim, steps)


def bench_cores(sizes: list[int], particle_steps: float) -> list[dict]:
    """Throughput of k independent jobs at once (how workers use cores), k = 1..cpu_count.

    The engine has no threaded kernel; a machine's cores are used by running jobs side by
    side (one worker process per core). Aggregate rate = sum of particle-steps / slowest
    job's wall time.
    """
    import multiprocessing as mp

    rows = []
    cores = os.cpu_count() or 1
    ctx = mp.get_context("spawn")
    for n in sizes:
        S.settled_box(n)  # settle once, in this process, before the jobs read the cache
        steps = ladder_steps(n, particle_steps)
        for k in sorted({1, cores}):
            with ctx.Pool(k) as pool:
                start_at = time.time() + 30.0
                results = pool.map(_stepping_job, [(n, steps, start_at)] * k)
            wall = max(w for w, _ in results)
            rows.append({"N": n, "jobs": k, "steps": steps, "wall_s": wall,
                         "aggregate_rate_wall": k * n * steps / wall,
                         "per_job_rate_cpu": sum(n * steps / c for _, c in results) / k})
            print(f"  N={n}, {k} job(s) at once: {fmt_rate(rows[-1]['aggregate_rate_wall'])} "
                  "particle-steps per wall-second in all", flush=True)
    print(table(["N", "jobs at once", "steps each", "slowest wall [s]", "aggregate particle-steps/wall-s",
                 "per-job particle-steps/CPU-s", "speed-up over 1 job"],
                [[r["N"], r["jobs"], r["steps"], f"{r['wall_s']:.2f}", fmt_rate(r["aggregate_rate_wall"]),
                  fmt_rate(r["per_job_rate_cpu"]),
                  f"{r['aggregate_rate_wall'] / next(x for x in rows if x['N'] == r['N'] and x['jobs'] == 1)['aggregate_rate_wall']:.2f}"]
                 for r in rows]))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="short smoke mode")
    ap.add_argument("--only", nargs="*", choices=["presets", "compile", "features", "ladder", "cores"],
                    help="run only these sections")
    ap.add_argument("--json", type=Path, help="write all rows here")
    args = ap.parse_args()
    sections = set(args.only or ["presets", "compile", "features", "ladder", "cores"])
    out: dict = {"load_average_before": S.load_average(), "quick": args.quick}
    print(f"load average before: {out['load_average_before']}; single-threaded engine "
          f"(one job = one core); dt = t_c/50 = {S.run_dt_s():.4g} s for the box scenes")
    if "compile" in sections:
        print("\n## compile time (fresh processes)")
        out["compile"] = bench_compile()
    if "presets" in sections:
        print("\n## presets via runout.pipeline.run_request(outputs=['runout'])")
        out["presets"] = bench_presets(args.quick)
    if "features" in sections:
        print("\n## feature specialisation (same settled packing, three laws)")
        out["features"] = (bench_features(500, 200, 2) if args.quick else bench_features(2000, 1000, 3))
    if "ladder" in sections:
        print("\n## scale ladder (seed law, box settling, single thread)")
        out["ladder"] = (bench_ladder([1000, 3000], 1e6, 2) if args.quick
                         else bench_ladder([1000, 10000, 100000], 3e6, 3))
    if "cores" in sections:
        print("\n## all cores: independent jobs side by side (seed law, box scene)")
        out["cores"] = (bench_cores([1000], 1e6) if args.quick else bench_cores([10000, 100000], 2e7))
    out["load_average_after"] = S.load_average()
    print(f"\nload average after: {out['load_average_after']}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
