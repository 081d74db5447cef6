"""Our engine against LAMMPS on the same box scene, one core each, in one benchmark run.

    python benchmarks/bench_lammps.py                      # N = 1e3, 1e4
    python benchmarks/bench_lammps.py --sizes 1000 10000 100000 --laws full sliding
    python benchmarks/bench_lammps.py --quick

LAMMPS is not a dependency of runout: it lives in its own venv (docs/benchmarks.md),

    python -m venv /tmp/lammps-venv
    /tmp/lammps-venv/bin/pip install "lammps[mpi]==2025.7.22.4.0" numpy

and this script runs it as a child process of that venv's python (this same file with
--worker), with the venv's lib folder on LD_LIBRARY_PATH (libmpi.so.12) and one OpenMP
thread, no mpirun, no suffix styles. Both codes step the same settled packing (written to
a LAMMPS data file) from rest with a fresh contact history, at the same dt, skin and
number of steps; rates are particle-steps per CPU-second of each process.

Contact-law mapping (shared/reference/contact-law.md): `hooke k_n gamma_n` with
`damping velocity` (absolute gamma_n); `tangential linear_history k_t x mu_t` with
x = gamma_t/gamma_n; `rolling sds 4k_r 4gamma_r 2mu_r` (LAMMPS uses R_eff where
MercuryDPM uses d_eff = 2 R_eff); `twisting sds k_o d^2 gamma_o d^2 mu_o d` in torque
units with d = d_eff (r for a pair of equal spheres, 2r against a wall).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import time
from pathlib import Path

LAMMPS_VENV = Path(os.environ.get("LAMMPS_VENV", "/tmp/lammps-venv"))


# --- LAMMPS side (runs inside the LAMMPS venv; imports nothing from runout) -----------


def lammps_coeffs(law: dict, d_eff_m: float) -> str:
    """pair_coeff / wall/gran model arguments for our law (a dict of ContactLaw fields)."""
    kn, gn = law["kn"], law["gn"]
    args = f"hooke {kn!r} {gn!r}"
    if law.get("sliding"):
        kt, gt, mut = law["sliding"]
        args += f" tangential linear_history {kt!r} {gt / gn!r} {mut!r}"
    else:
        args += " tangential linear_nohistory 0.0 0.0"
    args += " damping velocity"
    if law.get("rolling"):
        kr, gr, mur = law["rolling"]
        args += f" rolling sds {4 * kr!r} {4 * gr!r} {2 * mur!r}"
    if law.get("torsion"):
        ko, go, muo = law["torsion"]
        d = d_eff_m
        args += f" twisting sds {ko * d * d!r} {go * d * d!r} {muo * d!r}"
    return args


def preamble(data_file, skin_m: float, pair: str, gravity_m_s2: float) -> str:
    """SI units, spheres from `data_file` in a fixed box, `pair granular` with `pair`,
    gravity along -z: the opening of every LAMMPS input of the benchmarks."""
    return f"""units si
atom_style sphere
dimension 3
boundary f f f
newton off
comm_modify vel yes
read_data {data_file}
neighbor {skin_m!r} bin
neigh_modify delay 0 every 1 check yes
pair_style granular
pair_coeff * * {pair}
fix grav all gravity {gravity_m_s2!r} vector 0 0 -1
"""


def lammps_worker(spec: dict) -> dict:
    from lammps import lammps

    lmp = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    r, side, law = spec["radius_m"], spec["side_m"], spec["law"]
    pair = lammps_coeffs(law, r)  # pair of equal spheres: d_eff = 2 R_eff = r
    wall = lammps_coeffs(law, 2.0 * r)  # wall: R_eff = r, d_eff = 2r
    lmp.commands_string(preamble(spec["data_file"], spec["skin_m"], pair, spec["gravity_m_s2"]) + f"""
fix integrate all nve/sphere
fix wall_z all wall/gran granular {wall} zplane 0.0 NULL
fix wall_x all wall/gran granular {wall} xplane 0.0 {side!r}
fix wall_y all wall/gran granular {wall} yplane 0.0 {side!r}
timestep {spec['dt_s']!r}
compute erot all erotate/sphere
thermo_style custom step ke c_erot
thermo 0
run {spec['warmup_steps']}
""")
    best = None
    for _ in range(spec["repeats"]):
        w0, c0 = time.perf_counter(), time.process_time()
        lmp.command(f"run {spec['steps']} pre no post no")
        t = (time.process_time() - c0, time.perf_counter() - w0)
        best = t if best is None or t < best else best
    lmp.command("run 0 post no")
    ke = lmp.get_thermo("ke") + lmp.get_thermo("c_erot")
    result = {"cpu_s": best[0], "wall_s": best[1], "kinetic_energy_j": ke,
              "natoms": lmp.get_natoms(), "version": lmp.version()}
    lmp.close()
    return result


# --- our side ------------------------------------------------------------------------


def law_dict(law) -> dict:
    def mode(s):
        return [s.stiffness_n_m, s.damping_n_s_m, s.friction] if s.active else None

    return {"kn": law.normal_stiffness_n_m, "gn": law.normal_damping_n_s_m,
            "sliding": mode(law.sliding), "rolling": mode(law.rolling), "torsion": mode(law.torsion)}


def run_lammps(spec: dict) -> dict:
    python = LAMMPS_VENV / "bin" / "python"
    if not python.exists():
        raise RuntimeError(f"no LAMMPS venv at {LAMMPS_VENV}: see docs/benchmarks.md")
    env = dict(os.environ, OMP_NUM_THREADS="1",
               LD_LIBRARY_PATH=f"{LAMMPS_VENV / 'lib'}:{os.environ.get('LD_LIBRARY_PATH', '')}")
    res = subprocess.run([str(python), __file__, "--worker", json.dumps(spec)], env=env,
                         capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"LAMMPS worker failed:\n{res.stderr[-3000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def compare(n: int, variant: str, particle_steps: float, repeats: int, lammps_skins=()) -> dict:
    import _scenes as S

    packing = S.settled_box(n)
    law = S.law_variant(variant)
    steps = max(20, int(particle_steps / n))
    data = S.CACHE_DIR / f"box_n{n}.data"
    top = 3.0 * float(packing.position_m[:, 2].max() + packing.radius_m.max())
    S.write_lammps_data(data, packing, top)

    sim = S.box_simulation(packing, law)
    warmup = 5
    sim.step(warmup)
    ours_cpu, ours_wall = min(S.timed_steps(sim, steps)[::-1] for _ in range(repeats))
    ours_ke = sim.kinetic_energy_j()

    spec = {"data_file": str(data), "radius_m": S.RADIUS_M, "side_m": packing.side_m,
            "skin_m": sim.skin_m, "dt_s": sim.dt_s, "gravity_m_s2": S.GRAVITY_M_S2,
            "law": law_dict(law), "steps": steps, "repeats": repeats, "warmup_steps": warmup}
    lmp = run_lammps(spec)
    skins = {sim.skin_m / S.RADIUS_M: lmp["cpu_s"]}
    for ratio in lammps_skins:  # LAMMPS at other skins: its best rate is the one compared
        other = run_lammps({**spec, "skin_m": ratio * S.RADIUS_M})
        skins[ratio] = other["cpu_s"]
        if other["cpu_s"] < lmp["cpu_s"]:
            lmp = other
    if lmp["natoms"] != n:
        raise RuntimeError(f"LAMMPS lost atoms: {lmp['natoms']} of {n}")
    row = {"N": n, "law": variant, "kernel": sim.features.tag, "steps": steps, "repeats": repeats,
           "dt_s": sim.dt_s, "contacts_per_particle": S.contacts_per_particle(sim),
           "ours_cpu_s": ours_cpu, "ours_wall_s": ours_wall, "lammps_cpu_s": lmp["cpu_s"],
           "lammps_wall_s": lmp["wall_s"], "ours_rate": S.rate(n, steps, ours_cpu),
           "lammps_rate": S.rate(n, steps, lmp["cpu_s"]), "ours_ke_j": ours_ke,
           "lammps_ke_j": lmp["kinetic_energy_j"], "lammps_version": lmp["version"],
           "lammps_rate_by_skin": {f"{k:g}R": S.rate(n, steps, v) for k, v in skins.items()}}
    row["ratio"] = row["ours_rate"] / row["lammps_rate"]
    print(f"  N={n} {variant}: ours {row['ours_rate']:.3g}, LAMMPS {row['lammps_rate']:.3g} "
          f"particle-steps/CPU-s (by skin: {', '.join(f'{k} {v:.3g}' for k, v in row['lammps_rate_by_skin'].items())}), "
          f"ratio {row['ratio']:.2f}", flush=True)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--quick", action="store_true", help="N = 1000 only, few steps")
    ap.add_argument("--sizes", type=int, nargs="*", default=[1000, 10000])
    ap.add_argument("--laws", nargs="*", default=["full"], choices=["full", "sliding", "normal"])
    ap.add_argument("--particle-steps", type=float, default=3e6, help="per timed repeat")
    ap.add_argument("--repeats", type=int, default=3, help="best of this many")
    ap.add_argument("--lammps-skins", type=float, nargs="*", default=[],
                    help="also run LAMMPS with these skins (x R) and compare against its fastest")
    ap.add_argument("--json", type=Path, help="write the rows here")
    args = ap.parse_args()
    if args.worker:
        print(json.dumps(lammps_worker(json.loads(args.worker))))
        return
    import _scenes as S
    from bench_engine import table

    sizes, pst, reps = ([1000], 5e5, 1) if args.quick else (args.sizes, args.particle_steps, args.repeats)
    print(f"load average before: {S.load_average()}; one core each, CPU time of each process")
    rows = [compare(n, variant, pst, reps, args.lammps_skins) for n in sizes for variant in args.laws]
    print(table(["N", "law", "kernel", f"steps (best of {reps})", "contacts/particle",
                 "ours particle-steps/CPU-s", "LAMMPS particle-steps/CPU-s", "ours/LAMMPS",
                 "ours wall [s]", "LAMMPS wall [s]", "E_kin ours [J]", "E_kin LAMMPS [J]"],
                [[r["N"], r["law"], r["kernel"], r["steps"], f"{r['contacts_per_particle']:.2f}",
                  f"{r['ours_rate']:.3g}", f"{r['lammps_rate']:.3g}", f"{r['ratio']:.2f}",
                  f"{r['ours_wall_s']:.2f}", f"{r['lammps_wall_s']:.2f}", f"{r['ours_ke_j']:.3g}",
                  f"{r['lammps_ke_j']:.3g}"] for r in rows]))
    print(f"LAMMPS version {rows[0]['lammps_version']}; load average after: {S.load_average()}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
