"""Scenes and meters shared by the engine and LAMMPS benchmarks.

The benchmark scene is a box settling: monodisperse spheres of the seed (R = 0.01 m,
2000 kg/m^3, Table 1 law) inserted by `engine.fill.fill_box` into a square box a few
layers deep, dropped under gravity for long enough to form a dense packing (about six
contacts per particle), then stepped at dt = t_c/50 from rest. Settling runs at the
coarser dt = t_c/10: it only has to produce the packing, not accurate physics, and it
is the most expensive part at N = 1e5. Settled packings are cached in an .npz file so
that both benchmarks (and repeated runs) step exactly the same configuration.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from engine.contact_law import ContactLaw, seed_table1_law
from engine.fill import fill_box
from engine.simulation import Simulation
from engine.timestep import contact_timing
from engine.walls import channel_walls

RADIUS_M = 0.01
DENSITY_KG_M3 = 2000.0
GRAVITY_M_S2 = 9.81
LAYERS = 6  # settled depth in diameters, sets the box footprint for a given N
SETTLED_SOLID_FRACTION = 0.60  # only used to size the box
SETTLE_DT_FRACTION = 0.1  # of t_c, settling only
RUN_DT_FRACTION = 0.02  # of t_c: the seed's t_c/50
CACHE_DIR = Path(os.environ.get("RUNOUT_BENCH_DIR", "/tmp/runout-bench"))


#: the Hertz-Mindlin law of preset paper-mono-a1.1-hertz with the seed's torsion spring too, so
#: that it compiles the modes of 'full' (SRT): its steps compared with the linear law's
HERTZ_BENCH = dict(young_1_pa=1.0e7, poisson_1=0.3, young_2_pa=1.0e7, poisson_2=0.3)


def law_variant(name: str):
    """'full' (Table 1), 'sliding' (rolling and torsion off), 'normal' (frictionless) or
    'hertz' (Hertz-Mindlin, E = 1e7 Pa, nu = 0.3, e = 0.5, mu_s = 0.5, Table 1's rolling and
    torsion springs) or 'hertz_type_a' (the same with EDEM's constant rolling torque,
    mu_r = Table 1's 0.05, instead of the rolling spring)."""
    full = seed_table1_law()
    if name in ("hertz", "hertz_type_a"):
        from engine.contact.hertz_mindlin import HertzMindlinLaw

        rolling = dict(rolling=full.rolling) if name == "hertz" else dict(rolling_torque_friction=full.rolling.friction)
        return HertzMindlinLaw.of_materials(*HERTZ_BENCH.values(), restitution=0.5, sliding_friction=0.5,
                                            torsion=full.torsion, **rolling)
    if name == "full":
        return full
    if name == "sliding":
        return ContactLaw(full.normal_stiffness_n_m, full.normal_damping_n_s_m, full.sliding)
    if name == "normal":
        return ContactLaw(full.normal_stiffness_n_m, full.normal_damping_n_s_m)
    raise ValueError(f"unknown law variant {name!r}")


def collision_time_s() -> float:
    return contact_timing(seed_table1_law(), None, RADIUS_M, DENSITY_KG_M3).collision_time_s


def run_dt_s() -> float:
    return RUN_DT_FRACTION * collision_time_s()


def box_side_m(n: int, layers: int = LAYERS) -> float:
    """Square footprint that holds n spheres about `layers` diameters deep when settled."""
    volume = n * 4.0 / 3.0 * math.pi * RADIUS_M**3 / SETTLED_SOLID_FRACTION
    return math.sqrt(volume / (layers * 2.0 * RADIUS_M))


@dataclass(frozen=True)
class Packing:
    position_m: np.ndarray  # (N, 3), spatially ordered by fill_box
    radius_m: np.ndarray  # (N,)
    side_m: float  # square box 0..side in x and y, floor at z = 0
    settle_s: float  # simulated settling time
    settle_wall_s: float  # wall time spent settling (0 when loaded from the cache)
    kinetic_energy_ratio: float  # E_kin / (M g d) when settling stopped

    @property
    def n(self) -> int:
        return len(self.radius_m)


def box_walls(side_m: float):
    """Floor and four side walls (channel_walls without a gate)."""
    return channel_walls(side_m, side_m, None)


def box_simulation(packing: Packing, law: ContactLaw, dt_s: float | None = None, **threads) -> Simulation:
    """A fresh Simulation at rest on the packing (no contact history yet); `threads`:
    Simulation's threads= and threaded=."""
    return Simulation(packing.position_m, packing.radius_m, DENSITY_KG_M3, law,
                      box_walls(packing.side_m), run_dt_s() if dt_s is None else dt_s,
                      gravity_m_s2=GRAVITY_M_S2, **threads)


def settled_box(n: int, seed: int = 1, layers: int = LAYERS, *, log=print, threads: int = 1) -> Packing:
    """Fill, drop and settle n seed spheres in a box (cached on disk by n, seed, layers).

    `threads` > 1 settles with the threaded kernel (a different packing at rounding level,
    as good a benchmark scene; the cache keeps whichever was settled first)."""
    path = CACHE_DIR / f"box_n{n}_s{seed}_l{layers}.npz"
    if path.exists():
        d = np.load(path)
        return Packing(d["position_m"], d["radius_m"], float(d["side_m"]), float(d["settle_s"]),
                       0.0, float(d["kinetic_energy_ratio"]))
    side = box_side_m(n, layers)
    rng = np.random.default_rng(seed)
    pos, rad = fill_box(np.full(n, RADIUS_M), (0.0, side), (0.0, side), rng)
    # long enough for the top particle to fall to the floor and the packing to calm down
    settle_s = math.sqrt(2.0 * float(pos[:, 2].max()) / GRAVITY_M_S2) + 0.3
    dt = SETTLE_DT_FRACTION * collision_time_s()
    sim = Simulation(pos, rad, DENSITY_KG_M3, seed_table1_law(), box_walls(side), dt,
                     gravity_m_s2=GRAVITY_M_S2, threads=threads)
    t0 = time.perf_counter()
    sim.step(int(math.ceil(settle_s / dt)))
    wall = time.perf_counter() - t0
    ratio = sim.kinetic_energy_j() / (sim.mass.sum() * GRAVITY_M_S2 * 2.0 * RADIUS_M)
    log(f"  settled N={n} in a {side:.3f} m box: {settle_s:.3f} s simulated at dt=t_c/10, "
        f"{wall:.1f} s wall, E_kin/(M g d) = {ratio:.2e}")
    CACHE_DIR.mkdir(parents=True, exist_ok=True)
    np.savez(path, position_m=sim.pos, radius_m=sim.rad, side_m=side, settle_s=settle_s,
             kinetic_energy_ratio=ratio)
    return Packing(sim.pos.copy(), sim.rad.copy(), side, settle_s, wall, float(ratio))


def contacts_per_particle(sim: Simulation) -> float:
    """Mean touching neighbours (pairs count for both particles) in the current state."""
    start, j = sim.nb_start, sim.nb_j
    pos, rad = sim.pos, sim.rad
    i = np.repeat(np.arange(len(rad)), np.diff(start))
    jj = j[: start[-1]]
    gap = np.linalg.norm(pos[i] - pos[jj], axis=1) - rad[i] - rad[jj]
    return 2.0 * float(np.count_nonzero(gap < 0.0)) / len(rad)


def timed_steps(sim: Simulation, steps: int) -> tuple[float, float]:
    """(wall seconds, CPU seconds of this process) for sim.step(steps)."""
    w0, c0 = time.perf_counter(), time.process_time()
    sim.step(steps)
    return time.perf_counter() - w0, time.process_time() - c0


def array_bytes(sim: Simulation) -> int:
    """Bytes of the engine's arrays (Simulation.array_bytes)."""
    return sim.array_bytes


def rss_bytes() -> int:
    """Current resident set size of this process (Linux)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def load_average() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def rate(n: int, steps: int, seconds: float) -> float:
    return n * steps / seconds if seconds > 0 else float("nan")


def write_lammps_data(path: Path, packing: Packing, top_m: float) -> None:
    """atom_style sphere data file: id type diameter density x y z, box 0..side, 0..top."""
    n = packing.n
    rows = np.column_stack([np.arange(1, n + 1), np.ones(n), 2.0 * packing.radius_m,
                            np.full(n, DENSITY_KG_M3), packing.position_m])
    with open(path, "w") as f:
        f.write(f"runout benchmark packing, N={n}\n\n{n} atoms\n1 atom types\n\n")
        f.write(f"0.0 {packing.side_m!r} xlo xhi\n0.0 {packing.side_m!r} ylo yhi\n"
                f"0.0 {top_m!r} zlo zhi\n\nAtoms # sphere\n\n")
        np.savetxt(f, rows, fmt=["%d", "%d", "%.17g", "%.17g", "%.17g", "%.17g", "%.17g"])

