"""Where a tall column's settling time goes (issue 29 section 4): the kinetic energy over time,
the column's top and the share of the kinetic energy in each quarter of its height.

    python benchmarks/settling_phases.py                                  # deposited, N = 6000, H about 1 m
    python benchmarks/settling_phases.py --packing poured --count 3000
    python benchmarks/settling_phases.py --normal-damping-factor 13       # e 0.92 -> about 0.3 while settling
    python benchmarks/settling_phases.py --stretch 1.0                    # as deposited: no fall
    python benchmarks/settling_phases.py --redeposit-below 1e-3           # the splash put back by hand

The scene: the seed's spheres and law (paper-mono-a1.1) in a reservoir of `--width-m` x
`--reservoir-m` (default 0.15 m x 0.3 m, the seed's channel width), filled with `--count`
spheres by run.settling.packing (engine.column.build_column), settled at the plan's
settling step (t_c/25) until E_kin < 1e-4 M g d_mean after 0.2 s (the product's criterion,
engine.column.SettlingCriterion), in chunks of `--chunk` steps. Printed every `--every`
chunks: the time, E_kin / (M g d_mean), the top of the highest sphere, the largest and the
rms speed and the share of sum v^2 held by the spheres in each quarter of the top's height.
`--normal-damping-factor F` settles under the scene's law with its normal damping times F
(the walls' too) and releases nothing: what a more dissipative contact changes.
`--threads T` steps with the threaded kernel on T threads (the product's choice from 5e4
grains). `--drag-after-s S` (measured, not adopted: docs/accuracy.md): from S on, every
`--chunk` steps, each velocity and spin is scaled by exp(-chunk dt / `--drag-tau-s`), a
background drag on the lab frame (`--drag-mode up`: only the rising velocities).
`--redeposit-below R`: once the kinetic energy of the spheres in contact (with a sphere or
the floor) is under R M g d_mean, every sphere in flight (no contact) is put back on the
column geometrically (engine.packing.deposit_onto: dropped at a random place in the
reservoir and rolled into a pocket of the fixed column, at rest), then the settling goes
on: what the splash costs.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np


#: a sphere within this many radii of another (or of the floor) is not in flight: a sphere
#: put back lies a gap of 1e-3 r clear of its support until it has settled onto it
FLIGHT_TOLERANCE = 0.05


def in_flight(pos: np.ndarray, rad: np.ndarray) -> np.ndarray:
    """The spheres near no other sphere and not on the floor (z = 0)."""
    from scipy.spatial import cKDTree

    tol = FLIGHT_TOLERANCE * float(rad.max())
    near = np.zeros(len(rad), dtype=bool)
    pairs = cKDTree(pos).query_pairs(2.0 * float(rad.max()) + tol, output_type="ndarray")
    d = np.linalg.norm(pos[pairs[:, 0]] - pos[pairs[:, 1]], axis=1)
    hit = pairs[d < rad[pairs[:, 0]] + rad[pairs[:, 1]] + tol]
    near[hit[:, 0]] = near[hit[:, 1]] = True
    return ~near & (pos[:, 2] - rad > tol)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--count", type=int, default=6000)
    ap.add_argument("--packing", choices=["deposited", "poured"], default="deposited")
    ap.add_argument("--width-m", type=float, default=0.15)
    ap.add_argument("--reservoir-m", type=float, default=0.3)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--chunk", type=int, default=20, help="steps between two looks at the kinetic energy")
    ap.add_argument("--every", type=int, default=15, help="chunks between two printed lines")
    ap.add_argument("--normal-damping-factor", type=float, default=1.0)
    ap.add_argument("--stretch", type=float, default=None,
                    help="the deposited heights' stretch (default engine.packing.COLUMN_STRETCH)")
    ap.add_argument("--max-time-s", type=float, default=3.0)
    ap.add_argument("--redeposit-below", type=float, default=None,
                    help="put the spheres in flight back once the rest's E_kin / (M g d) is under this")
    ap.add_argument("--threads", type=int, default=1, help="more than 1: the threaded kernel on that many")
    ap.add_argument("--drag-after-s", type=float, default=None,
                    help="from this time on, scale every velocity by exp(-chunk dt / tau) after each chunk")
    ap.add_argument("--drag-tau-s", type=float, default=0.02)
    ap.add_argument("--drag-mode", choices=["all", "up"], default="all",
                    help="all: every velocity and spin; up: only the upward velocities")
    args = ap.parse_args()

    import engine.column as column
    from api_schemas import get_preset
    from api_schemas.request import SimulationRequest
    from engine import psd as psd_mod
    from engine.observables.packing import packing_statistics
    from runout.pipeline import request_channel
    from runout.plan import engine_psd, plan, scene_laws

    body = get_preset("paper-mono-a1.1").as_json()
    body["scene"]["channel"].update(reservoir_length_m=args.reservoir_m, width_m=args.width_m,
                                    length_m=10 * args.reservoir_m, height_m=2.5)
    body["scene"]["particles"]["count"] = args.count
    body["run"]["settling"]["packing"] = args.packing
    body["outputs"] = ["runout"]
    request = SimulationRequest.model_validate(body)
    the_plan = plan(request)
    radii = psd_mod.sample_radii(engine_psd(request.scene.particles.psd), the_plan.particle_count,
                                 np.random.default_rng(args.seed))
    law, wall_law = scene_laws(request)
    scene = column.ColumnScene(request_channel(request), radii, request.scene.material.density_kg_m3, law,
                               the_plan.dt_s, wall_law=wall_law, threads=args.threads, threaded=args.threads > 1)
    if args.stretch is not None:
        from functools import partial

        from engine.packing import deposit_box

        column.PACKINGS["deposited"] = partial(deposit_box, stretch=args.stretch)
    sim = column.build_column(scene, np.random.default_rng(args.seed), args.packing)
    sim.set_time_step(the_plan.settling_dt_s)
    if args.normal_damping_factor != 1.0:
        def damped(x):
            return None if x is None else dataclasses.replace(
                x, normal_damping_n_s_m=x.normal_damping_n_s_m * args.normal_damping_factor)
        sim.set_law(damped(law), damped(wall_law))
    criterion = column.SettlingCriterion()
    scale = float(sim.mass.sum()) * 9.81 * 2.0 * float(np.mean(sim.rad))
    print(f"N = {sim.pos.shape[0]}, {args.packing} (stretch {args.stretch or 'default'}), dt = {sim.dt_s:.3e} s, normal damping x "
          f"{args.normal_damping_factor:g}")
    t0 = time.perf_counter()
    chunks, settled, redeposited, stepping = 0, None, 0, 0.0
    rng = np.random.default_rng(args.seed + 1)
    from engine.packing import deposit_onto
    while sim.time_s < args.max_time_s:
        t_run = time.perf_counter()
        sim.run(args.chunk)
        stepping += time.perf_counter() - t_run
        chunks += 1
        if args.drag_after_s is not None and sim.time_s >= args.drag_after_s:
            factor = float(np.exp(-args.chunk * sim.dt_s / args.drag_tau_s))
            if args.drag_mode == "all":
                sim.vel *= factor
                sim.omg *= factor
            else:
                up = sim.vel[:, 2] > 0.0
                sim.vel[up, 2] *= factor
        ratio = sim.kinetic_energy_j() / scale
        if args.redeposit_below is not None and sim.time_s >= criterion.min_time_s and ratio >= criterion.kinetic_energy_ratio:
            loose = in_flight(sim.pos, sim.rad)
            v2 = np.sum(sim.vel ** 2, axis=1)
            bulk = 0.5 * float(np.sum(sim.mass[~loose] * v2[~loose])) / scale
            if loose.any() and bulk < args.redeposit_below:
                idx = np.flatnonzero(loose)
                new = deposit_onto(sim.pos[~loose], sim.rad[~loose], sim.rad[idx], (0.0, args.width_m),
                                   (0.0, args.reservoir_m), rng)
                sim.park(idx, new)
                sim.unpark(idx, new, np.zeros((idx.size, 3)))
                redeposited += idx.size
                print(f"t = {sim.time_s:.3f} s: {idx.size} spheres in flight put back (the rest at "
                      f"E_kin/(M g d) = {bulk:.2e})", flush=True)
                ratio = sim.kinetic_energy_j() / scale
        if chunks % args.every == 0:
            z, v2 = sim.pos[:, 2], np.sum(sim.vel ** 2, axis=1)
            flying = in_flight(sim.pos, sim.rad)
            print(f"  in flight: {int(flying.sum())} spheres, E_kin/(M g d) of the rest "
                  f"{0.5 * float(np.sum(sim.mass[~flying] * v2[~flying])) / scale:.2e}")
            top = float(np.max(z + sim.rad))
            edges = top * np.array([0.0, 0.25, 0.5, 0.75, 1.0 + 1e-9])
            share = [float(v2[(z >= a) & (z < b)].sum() / max(v2.sum(), 1e-300)) for a, b in zip(edges, edges[1:])]
            print(f"t = {sim.time_s:.3f} s ({time.perf_counter() - t0:.1f} s wall; stepping "
                  f"{sim.pos.shape[0] * sim.steps / stepping:.3g} particle-steps/s so far, "
                  f"{sim.rebuilds} list builds in {sim.steps} steps)  "
                  f"E_kin/(M g d) = {ratio:.2e}  top = {top:.3f} m  "
                  f"v_max = {np.sqrt(v2.max()):.3f}  v_rms = {np.sqrt(v2.mean()):.4f} m/s  "
                  f"share of v^2 by quarter (bottom first) = {[round(x, 2) for x in share]}", flush=True)
        if sim.time_s >= criterion.min_time_s and ratio < criterion.kinetic_energy_ratio:
            settled = sim.time_s
            break
    stats = packing_statistics(sim.pos, sim.rad, (0.0, args.width_m), (0.0, args.reservoir_m),
                               normal_stiffness_n_m=getattr(request.scene.contact.normal, "stiffness_n_m", 1.0))
    print(f"settled at {settled} s after {sim.steps} steps ({time.perf_counter() - t0:.1f} s wall), "
          f"{redeposited} spheres put back; H = "
          f"{column.column_height_m(sim):.4f} m; " + ", ".join(
              f"{k} {v:.4g}" for k, v in stats.as_dict().items() if isinstance(v, float)))


if __name__ == "__main__":
    main()
