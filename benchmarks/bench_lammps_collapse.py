"""A column collapse in our engine and in LAMMPS over several seeds: run-out mean and spread.

    python benchmarks/bench_lammps_collapse.py                                  # paper-mono-a1.1-hertz, seeds 1-5
    python benchmarks/bench_lammps_collapse.py --preset paper-mono-a1.1 --seeds 1 2 3
    python benchmarks/bench_lammps_collapse.py --from-ours --lammps-settle-s 0.05    # LAMMPS from our settled column

Ours: one whole `python -m runout.interfaces.cli run --preset NAME --set run.seed=S --jobs 1 --quiet`
process a seed, settled-column cache off (every seed fills and settles by our protocol,
engine.column), its result.json `runout.final_m`.

LAMMPS: bench_time_to_answer.py's protocol (lammps_scene, lammps_once) with the fill of the
same seed: our fill's positions and radii (engine.column.build_column) written to a data
file, the channel walls as `fix wall/gran granular` planes and the gate as a plane
`unfix`ed at the release, the law mapped by bench_lammps.py (lammps_coeffs / law_dict: for
Hertz-Mindlin `hertz/material E e nu tangential mindlin NULL x_t mu_s damping
coeff_restitution` with the rolling sds mapping), the same dt and skin, settling for
`--lammps-settle-s` (1 s) with the gate closed by LAMMPS' own run (not our settling
protocol: the two codes release different settled columns from the same fill), then 2.5 s
after the release; the 95%-mass run-out of its last dump frame (our observable on its
particles). LAMMPS from its own venv (LAMMPS_VENV, default /tmp/lammps-venv), one MPI rank,
one OpenMP thread. With --from-ours the data file holds our settled column of the seed
instead (runout.pipeline's settling, positions at the release; LAMMPS starts it at rest
with no contact history and settles it --lammps-settle-s with the gate before the release).

Reported: each seed's run-out in both codes, each code's mean and sample standard deviation
over the seeds, and the difference of the means against the spread (the larger of the two
standard deviations) and against the standard error of the difference.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))

import bench_time_to_answer as T  # noqa: E402


def ours(preset: str, seed: int, tmp: Path) -> dict:
    out = Path(tempfile.mkdtemp(dir=tmp, prefix=f"ours-s{seed}-"))
    env = dict(os.environ, PYTHONPATH=str(REPO), RUNOUT_SETTLED_CACHE_DIR="off")
    command = [sys.executable, "-m", "runout.interfaces.cli", "run", "--preset", preset, "--set", f"run.seed={seed}",
               "--out", str(out / "r"), "--quiet", "--jobs", "1"]
    res, wall, cpu = T.timed_process(command, cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"runout run failed:\n{res.stderr[-3000:]}")
    summary = json.loads((out / "r" / "result.json").read_text())
    run = summary["runout"]
    return {"runout_m": run["final_m"], "stop_reason": run["stop_reason"], "stopped_at_s": run["stopped_at_s"],
            "wall_s": wall, "cpu_s": cpu, "N": summary["column"]["particle_count"]}


def from_our_settling(preset: str, seed: int, spec: dict) -> dict:
    """Replace the fill in spec's data file by our settled column of the same seed
    (runout.pipeline's settling, gate closed, positions at the release; LAMMPS starts it
    at rest with no contact history and re-settles it for --lammps-settle-s)."""
    import numpy as np

    from api_schemas import get_preset
    from runout.pipeline import _settle
    from runout.plan import plan

    request = get_preset(preset)
    request = request.model_copy(update={"run": request.run.model_copy(update={"seed": seed})})
    column = _settle(request, plan(request), seed, on_chunk=None, should_cancel=None)
    sim = column.sim
    data = Path(spec["data_file"])
    text = data.read_text()
    head = text[: text.index("Atoms # sphere")] + "Atoms # sphere\n\n"
    old = np.loadtxt(data, skiprows=head.count("\n"))
    if len(old) != len(sim.rad) or not np.allclose(old[:, 2], 2.0 * sim.rad):
        raise RuntimeError("our settled column is not the data file's particles")
    rows = np.column_stack([old[:, :4], sim.pos])
    with open(data, "w") as f:
        f.write(head)
        np.savetxt(f, rows, fmt=["%d", "%d", "%.17g", "%.17g", "%.17g", "%.17g", "%.17g"])
    return {"settling_time_s": column.settling.settling_time_s, "settled": column.settling.settled,
            "height_m": column.height_m}


def mean_sd(xs: list[float]) -> tuple[float, float]:
    return statistics.mean(xs), (statistics.stdev(xs) if len(xs) > 1 else math.nan)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="paper-mono-a1.1-hertz")
    ap.add_argument("--seeds", type=int, nargs="*", default=[1, 2, 3, 4, 5])
    ap.add_argument("--lammps-settle-s", type=float, default=1.0)
    ap.add_argument("--no-lammps", action="store_true")
    ap.add_argument("--from-ours", action="store_true",
                    help="LAMMPS starts from our settled column (then settles --lammps-settle-s itself)")
    ap.add_argument("--json", type=Path, help="write the rows here")
    args = ap.parse_args()
    T.SETTLE_S = args.lammps_settle_s
    tmp = Path(tempfile.mkdtemp(prefix="lammps-collapse-"))
    print(f"{args.preset}, seeds {args.seeds}; load average before: {T.load_average()}", flush=True)
    rows = []
    for seed in args.seeds:
        o = ours(args.preset, seed, tmp)
        row = {"seed": seed, "ours": o}
        if not args.no_lammps:
            spec = T.lammps_scene(args.preset, tmp, seed)
            if args.from_ours:
                spec["data_file"] = str(tmp / f"{args.preset}-s{seed}.data")
                row["our_settling"] = from_our_settling(args.preset, seed, spec)
            row["lammps"] = T.lammps_once(spec, tmp)
            row["lammps_input"] = spec["input"].read_text()
        rows.append(row)
        print(f"  seed {seed}: ours {o['runout_m']:.4f} m ({o['stop_reason']} at {o['stopped_at_s']:.2f} s, "
              f"{o['wall_s']:.1f} s wall)"
              + (f", LAMMPS {row['lammps']['runout_m']:.4f} m ({row['lammps']['wall_s']:.1f} s wall, "
                 f"CPU {row['lammps']['cpu_s']:.1f} s)" if "lammps" in row else "")
              + f"; load {T.load_average()}", flush=True)
    k = len(rows)
    mo, so = mean_sd([r["ours"]["runout_m"] for r in rows])
    print(f"\n| seed | ours L [m] | LAMMPS L [m] |\n|---|---|---|")
    for r in rows:
        print(f"| {r['seed']} | {r['ours']['runout_m']:.4f} | "
              + (f"{r['lammps']['runout_m']:.4f} |" if "lammps" in r else "n/a |"))
    if args.no_lammps:
        print(f"| mean +- sd | {mo:.4f} +- {so:.4f} | n/a |")
    else:
        ml, sl = mean_sd([r["lammps"]["runout_m"] for r in rows])
        se = math.sqrt((so**2 + sl**2) / k)
        print(f"| mean +- sd | {mo:.4f} +- {so:.4f} | {ml:.4f} +- {sl:.4f} |")
        print(f"\ndifference of the means (ours - LAMMPS) {mo - ml:+.4f} m = {(mo - ml) / ml:+.1%}; "
              f"largest seed-to-seed sd {max(so, sl):.4f} m; standard error of the difference {se:.4f} m; "
              f"within the spread: {abs(mo - ml) <= max(so, sl)}")
    print(f"load average after: {T.load_average()}; {time.strftime('%Y-%m-%d %H:%M %Z')}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
