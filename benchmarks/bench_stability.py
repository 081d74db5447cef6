"""The extreme-case matrix at full size, and the packing factor behind PACKING_SAFETY.

    python benchmarks/bench_stability.py            # small matrix + full-size columns, both laws
    python benchmarks/bench_stability.py --hertz    # the Hertz-Mindlin rows and the cost refusal only
    python benchmarks/bench_stability.py --packing  # largest bounded dt of a settled packing

Prints one row per case: outcome, dt, steps, energy error / tolerance, max overlap, and
the reason or warning. Figures go to docs/stability.md.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from engine.column import Channel, ColumnScene, SettlingCriterion, build_column, settle  # noqa: E402
from engine.contact_law import ContactLaw, seed_table1_law  # noqa: E402
from engine.simulation import Simulation  # noqa: E402
from engine.timestep import contact_timing  # noqa: E402
from engine.walls import channel_walls  # noqa: E402
from service.cost import estimate, exceeded_limits  # noqa: E402
from service.settings import Settings  # noqa: E402
from tests.stability.cases import Case, glass_request, run_case  # noqa: E402
from tests.stability.test_extreme_matrix import CASES  # noqa: E402
from tests.stability.test_extreme_matrix_hertz import CASES as HERTZ_CASES  # noqa: E402

SEED_CHANNEL = Channel()


def full_size_cases() -> list[Case]:
    """Seed geometry, 500 spheres of r = 1 cm (the seed's mono column), over k_n and dt."""
    base = dict(scene="column", radius_m=0.01, particles=500, channel=SEED_CHANNEL, zeta=0.027,
                duration_s=0.5)
    return [Case(kn=k, **base) for k in (1e2, 1e3, 2e4, 1e6)] + [
        Case(kn=2e4, size_ratio=2.0, **base),
        Case(kn=2e4, mu_t=10.0, **base),
        Case(kn=2e4, rolling=False, torsion=False, **base),
        Case(kn=2e4, dt_fraction=None, dt_over_allowed=1.0, **base),
        Case(kn=2e4, dt_fraction=None, dt_over_allowed=2.5, force_dt=True, **base),
    ]


def hertz_full_size_cases() -> list[Case]:
    """The seed geometry under Hertz-Mindlin: 500 spheres of r = 1 cm, E from the preset's 1e7 Pa
    up, dt = t_H/50 at sqrt(2 g H) of the channel (the request's default)."""
    base = dict(scene="column", radius_m=0.01, particles=500, channel=SEED_CHANNEL, duration_s=0.5,
                law="hertz_mindlin")
    return [Case(young_pa=e, **base) for e in (1e7, 1e8, 1e9)] + [
        Case(young_pa=1e7, size_ratio=2.0, **base),
        Case(young_pa=1e7, poisson=0.49, **base),
        Case(young_pa=1e7, restitution=0.05, **base),
        Case(young_pa=1e7, dt_fraction=None, dt_over_allowed=1.0, **base),
    ]


def hertz_cost(moduli=(1e7, 1e9, 7e10)) -> None:
    """The service's cost check on a full-size Hertz column (tests.stability.cases.glass_request)."""
    settings = Settings(data_dir=Path("/tmp/bench_stability_runout"))
    print(f"\nservice.cost on glass_request (20000 grains, 5 s; limits: {settings.max_steps:.3g} steps, "
          f"{settings.max_particle_steps:.3g} particle-steps)")
    print(f"{'E_Pa':>9s} {'dt_s':>9s} {'steps':>10s} {'particle_steps':>14s}  outcome")
    for e in moduli:
        request = glass_request(e)
        cost = estimate(request, settings)
        refused = exceeded_limits(request, cost, settings)
        notes = []
        for x in refused:  # the limit, and the reduced modulus the message names
            text = x.message.split("; at E = ")[0]
            if "reduced modulus of at most " in x.message:
                reduced = x.message.split("reduced modulus of at most ")[1].split(" Pa")[0]
                text += f"; a reduced modulus of at most {reduced} Pa fits"
            notes.append(f"{x.field}: {text}")
        print(f"{e:9.3g} {cost.dt_s:9.3g} {cost.steps:10d} {cost.particle_steps:14.3g}  "
              f"{'refused: ' + '; '.join(notes) if notes else 'accepted'}", flush=True)


def matrix(cases: list[Case]) -> None:
    width = max([58] + [len(c.label) for c in cases])
    print(f"{'case':{width}s} {'outcome':8s} {'dt_s':>9s} {'steps':>8s} {'dE/E_s':>9s} {'tol':>6s} "
          f"{'overlap':>7s} {'wall_s':>6s}  reason / warning")
    for case in cases:
        t0 = time.perf_counter()
        out = run_case(case, chunk_wall_s=0.2)
        note = (out.reason or "; ".join(out.warnings))[:110]
        print(f"{case.label:{width}s} {out.status:8s} {out.dt_s:9.3g} {out.steps:8d} "
              f"{out.energy_error_ratio:9.2g} {out.energy_tolerance_ratio:6.3g} "
              f"{out.max_overlap_ratio:7.3f} {time.perf_counter() - t0:6.1f}  {note}", flush=True)


def packing(n: int = 300, radius_m: float = 0.01) -> None:
    """Settle a frictionless packing, then run it at f x the single-contact limit."""
    ch = Channel(length_m=0.2, width_m=0.1, height_m=0.3, reservoir_length_m=0.1)
    settle_law = ContactLaw(2e4, 0.5)
    tc = contact_timing(settle_law, None, radius_m, 2000.0, max_radius_m=radius_m).collision_time_s
    sim = build_column(ColumnScene(ch, np.full(n, radius_m), 2000.0, settle_law, tc / 50),
                       np.random.default_rng(1))
    settle(sim, SettlingCriterion(min_time_s=0.3))
    d = np.linalg.norm(sim.pos[:, None] - sim.pos[None], axis=-1)
    np.fill_diagonal(d, 1.0)
    print(f"settled packing: {n} spheres, {(d < 2 * radius_m).sum() / n:.2f} pair contacts per sphere")
    walls = channel_walls(ch.length_m, ch.width_m, ch.reservoir_length_m)
    scale = float(sim.mass.sum()) * 9.81 * float(np.max(sim.pos[:, 2] + sim.rad))
    for name, law in (("undamped frictionless", ContactLaw(2e4, 0.0)),
                      ("seed damping, frictionless", ContactLaw(2e4, 0.5)),
                      ("seed Table 1", seed_table1_law())):
        limit = contact_timing(law, None, radius_m, 2000.0, max_radius_m=radius_m).stable_dt_s
        for f in (0.3, 0.4, 0.5, 0.6, 0.7, 0.75, 0.8, 0.9):
            rng = np.random.default_rng(0)
            s = Simulation(sim.pos, sim.rad, 2000.0, law, walls, f * limit,
                           velocity_m_s=1e-3 * rng.standard_normal((n, 3)))
            e0 = s.kinetic_energy_j() + s.potential_energy_j() + s.elastic_energy_j()
            worst, bounded = 0.0, True
            for _ in range(40):
                s.step(100)
                e = s.kinetic_energy_j() + s.potential_energy_j() + s.elastic_energy_j()
                worst = max(worst, (e - e0) / scale) if np.isfinite(e) else np.inf
                if worst > 1.0:
                    bounded = False
                    break
            print(f"{name:28s} dt = {f:.2f} x limit: {'bounded ' if bounded else 'unstable'} "
                  f"energy rise {worst:9.2e} M g H, max overlap {s.max_overlap_ratio:.3f}", flush=True)


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--packing", action="store_true")
    parser.add_argument("--small-only", action="store_true")
    parser.add_argument("--hertz", action="store_true", help="the Hertz-Mindlin rows only")
    args = parser.parse_args()
    if args.packing:
        packing()
    else:
        linear = [] if args.hertz else (CASES if args.small_only else CASES + full_size_cases())
        hertz = HERTZ_CASES if args.small_only else HERTZ_CASES + hertz_full_size_cases()
        matrix(linear + hertz)
        hertz_cost()
