"""The particle-level benchmark tests of Chung & Ooi (2011, "Benchmark tests for verifying
discrete element modelling codes at particle impact level", Granular Matter 13:643-656), run
on this engine and compared with the references of engine/verification/analytic.py.

Every test is one impact of one or two spheres, gravity off, stepped one velocity-Verlet step
at a time at a time step of DT_FRACTION of the analytic contact duration. Each comparison is
one record (`run_all()` gives them all, `format_table()` prints them):

    {"name": str, "inputs": {SI values used}, "measured": {quantity: value},
     "analytic": {quantity: value}, "relative_error": float | None,
     "tolerance": float | None, "passed": bool | None, "note": str | None}

`measured` and `analytic` always hold the same keys. `relative_error` is the largest
|measured - analytic| / |analytic| over the quantities whose analytic value is not zero
(a rolling-limit rebound angle is 0 and is left out of it). A record with "tolerance": null
is information, not a check ("passed": null): the oblique impacts below the sliding limit,
where the rigid-body theory neglects the Mindlin tangential elasticity the engine has.

Tests (Chung & Ooi's numbering where it is theirs; docs/contact-laws.md, "Particle-level
verification", has the table as `runout verify` prints it):
  1. two identical glass spheres, each at 10 m/s towards the other (relative 20 m/s, as
     the paper and the YADE script of its Test 1), elastic: duration, max overlap, max force;
  2. a sphere (R = 0.1 m, as the paper's Test 2) of glass and of aluminium alloy on a rigid
     wall at 0.2 m/s, elastic: the same three;
  3. a glass sphere on a rigid wall with e = 0.1 ... 1.0: rebound / impact speed against
     the damped Hertz impact (whose restitution is e for this law);
  4. an aluminium oxide sphere (R = 2.5 mm, as the paper's Test 4 after Kharaz et al. 2001)
     on a rigid wall at 3.9 m/s and 5 to 80 degrees from the normal, mu = 0.092, e = 0.98:
     tangential restitution, spin and rebound angle against the rigid-body gross-sliding
     solution above the sticking limit; below it, information only;
  7. a glass sphere (R = 0.01 m) and an aluminium alloy sphere (R = 0.005 m), elastic,
     normal impact at 2 m/s relative: duration, max overlap, max force with E*, R*, m* of
     the pair;
  L. the linear spring-dashpot law (engine.contact_law.ContactLaw) for comparison: a glass
     pair, duration and restitution against linear_spring_dashpot_impact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .analytic import (
    damped_hertz_impact,
    hertz_elastic_impact,
    linear_spring_dashpot_impact,
    oblique_sphere_wall_gross_sliding,
    oblique_sphere_wall_rolling_limit,
    oblique_sticking_limit_angle_deg,
)

#: the time step, as a fraction of the analytic contact duration of each impact
DT_FRACTION = 1.0 / 1000.0
#: the tolerance of every checked comparison (Chung & Ooi's "within 1%")
TOLERANCE = 0.01
#: the keys of every record
RECORD_KEYS = ("name", "inputs", "measured", "analytic", "relative_error", "tolerance", "passed", "note")
#: the restitutions of test 3
RESTITUTIONS = (0.1, 0.2, 0.3, 0.5, 0.7, 0.9, 1.0)
#: the incident angles (degrees from the wall normal) of test 4
OBLIQUE_ANGLES_DEG = (5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 45.0, 50.0, 60.0, 70.0, 80.0)
BELOW_SLIDING_NOTE = ("below the sticking limit: the rigid-body rolling limit (no tangential elasticity) is "
                      "shown; Mindlin's tangential compliance makes theory and engine differ here, so no "
                      "agreement is claimed")


@dataclass(frozen=True)
class Material:
    name: str
    young_pa: float
    poisson: float
    density_kg_m3: float


GLASS = Material("glass", 4.8e10, 0.20, 2800.0)
ALUMINIUM_ALLOY = Material("aluminium alloy", 7.0e10, 0.33, 2699.0)
ALUMINIUM_OXIDE = Material("aluminium oxide", 3.8e11, 0.23, 4000.0)
#: a rigid wall: E = inf, so that E* = E / (1 - nu^2) and G* = G / (2 - nu) of the sphere alone
RIGID_WALL = Material("rigid wall", math.inf, 0.0, math.inf)


def sphere_mass_kg(radius_m: float, density_kg_m3: float) -> float:
    return 4.0 / 3.0 * math.pi * radius_m**3 * density_kg_m3


def _hertz(m1: Material, m2: Material, restitution: float = 1.0, friction: float = 0.0):
    from engine.contact.hertz_mindlin import HertzMindlinLaw

    return HertzMindlinLaw.of_materials(m1.young_pa, m1.poisson, m2.young_pa, m2.poisson,
                                        restitution=restitution, sliding_friction=friction)


# --- one impact, sampled every step ------------------------------------------------------


@dataclass(frozen=True)
class Impact:
    """What one impact measured: the contact's duration (overlap > 0, its two zero crossings
    interpolated linearly between steps), the largest overlap and contact force seen at a
    step, and the velocities after separation."""

    contact_duration_s: float
    max_overlap_m: float
    max_force_n: float
    velocity_m_s: np.ndarray  # (n, 3) after separation
    angular_velocity_rad_s: np.ndarray  # (n, 3)


def _crossing(t0: float, d0: float, t1: float, d1: float) -> float:
    """The time the overlap crosses 0 between samples (t0, d0) and (t1, d1)."""
    return t0 + (t1 - t0) * d0 / (d0 - d1)


def _impact(sim, overlap, expected_duration_s: float) -> Impact:
    """Step `sim` one step at a time until the contact (overlap(sim) > 0) has begun and ended."""
    dt = sim.dt_s
    limit = int(20 * expected_duration_s / dt) + 1000
    t_prev, d_prev = sim.time_s, overlap(sim)
    start = end = None
    d_max = f_max = 0.0
    for _ in range(limit):
        sim.step(1)
        t, d = sim.time_s, overlap(sim)
        if d > 0.0:
            if start is None:
                start = _crossing(t_prev, d_prev, t, d) if d_prev <= 0.0 else t_prev
            d_max = max(d_max, d)
            f_max = max(f_max, float(np.linalg.norm(sim.frc[0])))
        elif start is not None:
            end = _crossing(t_prev, d_prev, t, d)
            break
        t_prev, d_prev = t, d
    if start is None or end is None:
        raise RuntimeError(f"the impact did not begin and end within {limit} steps")
    return Impact(end - start, d_max, f_max, sim.vel.copy(), sim.omg.copy())


def _pair(law, radii, densities, speeds, expected_duration_s: float) -> Impact:
    """Two spheres on the x axis, a gap of half a step's approach apart, sphere 0 at
    +speeds[0] and sphere 1 at -speeds[1]."""
    from engine.simulation import Simulation

    r = np.asarray(radii, float)
    approach = speeds[0] + speeds[1]
    dt = DT_FRACTION * expected_duration_s
    gap = 0.5 * approach * dt
    pos = np.array([[0.0, 0.0, 0.0], [r[0] + r[1] + gap, 0.0, 0.0]])
    vel = np.array([[speeds[0], 0.0, 0.0], [-speeds[1], 0.0, 0.0]])
    sim = Simulation(pos, r, np.asarray(densities, float), law, [], dt, velocity_m_s=vel, gravity_m_s2=0.0)

    def overlap(s) -> float:
        return float(r[0] + r[1] - np.linalg.norm(s.pos[1] - s.pos[0]))

    return _impact(sim, overlap, expected_duration_s)


def _on_wall(law, wall_law, radius_m: float, density_kg_m3: float, speed_m_s: float, angle_deg: float,
             expected_duration_s: float) -> Impact:
    """A sphere above the floor z = 0, at `speed_m_s` and `angle_deg` from the normal (the
    tangential component along +x), half a step's approach from touching."""
    from engine.simulation import Simulation
    from engine.walls import Wall

    theta = math.radians(angle_deg)
    v_t, v_n = speed_m_s * math.sin(theta), speed_m_s * math.cos(theta)
    dt = DT_FRACTION * expected_duration_s
    pos = np.array([[0.0, 0.0, radius_m + 0.5 * v_n * dt]])
    vel = np.array([[v_t, 0.0, -v_n]])
    sim = Simulation(pos, np.array([radius_m]), density_kg_m3, law, [Wall("floor", 2, 0.0, +1.0)], dt,
                     wall_law=wall_law, velocity_m_s=vel, gravity_m_s2=0.0)

    def overlap(s) -> float:
        return float(radius_m - s.pos[0, 2])

    return _impact(sim, overlap, expected_duration_s)


# --- records -----------------------------------------------------------------------------


def _record(name: str, inputs: dict, measured: dict, analytic: dict, tolerance: float | None,
            note: str | None = None) -> dict:
    errors = [abs(measured[k] - analytic[k]) / abs(analytic[k]) for k in analytic if analytic[k] != 0.0]
    worst = max(errors) if errors else None
    passed = None if tolerance is None or worst is None else bool(worst <= tolerance)
    return {"name": name, "inputs": inputs, "measured": {k: float(measured[k]) for k in analytic},
            "analytic": {k: float(v) for k, v in analytic.items()}, "relative_error": worst,
            "tolerance": tolerance, "passed": passed, "note": note}


def _elastic_quantities(impact: Impact) -> dict:
    return {"contact_duration_s": impact.contact_duration_s, "max_overlap_m": impact.max_overlap_m,
            "max_force_n": impact.max_force_n}


def _elastic_reference(ref: dict) -> dict:
    return {k: ref[k] for k in ("contact_duration_s", "max_overlap_m", "max_force_n")}


def elastic_pair(material: Material = GLASS, radius_m: float = 0.010,
                 speed_m_s: float = 10.0) -> list[dict]:
    """Test 1: elastic normal impact of two identical spheres, each at `speed_m_s` towards the other."""
    law = _hertz(material, material)
    m = sphere_mass_kg(radius_m, material.density_kg_m3)
    ref = hertz_elastic_impact(law.effective_modulus_pa, radius_m / 2.0, m / 2.0, 2.0 * speed_m_s)
    impact = _pair(law, (radius_m, radius_m), (material.density_kg_m3,) * 2, (speed_m_s, speed_m_s),
                   ref["contact_duration_s"])
    inputs = {"material": material.name, "E_pa": material.young_pa, "nu": material.poisson,
              "radius_m": radius_m, "density_kg_m3": material.density_kg_m3, "speed_m_s": speed_m_s,
              "relative_speed_m_s": 2.0 * speed_m_s, "restitution": 1.0,
              "dt_s": DT_FRACTION * ref["contact_duration_s"]}
    return [_record(f"1 sphere-sphere elastic, {material.name}", inputs, _elastic_quantities(impact),
                    _elastic_reference(ref), TOLERANCE)]


def elastic_wall(materials=(GLASS, ALUMINIUM_ALLOY), radius_m: float = 0.10,
                 speed_m_s: float = 0.2) -> list[dict]:
    """Test 2: elastic normal impact of a sphere on a rigid wall."""
    records = []
    for material in materials:
        law, wall_law = _hertz(material, material), _hertz(material, RIGID_WALL)
        m = sphere_mass_kg(radius_m, material.density_kg_m3)
        ref = hertz_elastic_impact(wall_law.effective_modulus_pa, radius_m, m, speed_m_s)
        impact = _on_wall(law, wall_law, radius_m, material.density_kg_m3, speed_m_s, 0.0, ref["contact_duration_s"])
        inputs = {"material": material.name, "E_pa": material.young_pa, "nu": material.poisson,
                  "radius_m": radius_m, "density_kg_m3": material.density_kg_m3, "speed_m_s": speed_m_s,
                  "restitution": 1.0, "wall": "rigid", "dt_s": DT_FRACTION * ref["contact_duration_s"]}
        records.append(_record(f"2 sphere-wall elastic, {material.name}", inputs, _elastic_quantities(impact),
                               _elastic_reference(ref), TOLERANCE))
    return records


def restitution_on_wall(restitutions=RESTITUTIONS, material: Material = GLASS, radius_m: float = 0.010,
                        speed_m_s: float = 1.0) -> list[dict]:
    """Test 3: normal impacts on a rigid wall at several restitutions: rebound / impact speed."""
    records = []
    m = sphere_mass_kg(radius_m, material.density_kg_m3)
    for e in restitutions:
        law, wall_law = _hertz(material, material, e), _hertz(material, RIGID_WALL, e)
        ref = damped_hertz_impact(wall_law.effective_modulus_pa, radius_m, m, speed_m_s, e)
        impact = _on_wall(law, wall_law, radius_m, material.density_kg_m3, speed_m_s, 0.0,
                          ref["contact_duration_s"])
        inputs = {"material": material.name, "E_pa": material.young_pa, "nu": material.poisson,
                  "radius_m": radius_m, "density_kg_m3": material.density_kg_m3, "speed_m_s": speed_m_s,
                  "restitution": e, "wall": "rigid", "dt_s": DT_FRACTION * ref["contact_duration_s"]}
        records.append(_record(f"3 restitution e={e:g}", inputs,
                               {"restitution": impact.velocity_m_s[0, 2] / speed_m_s},
                               {"restitution": ref["restitution"]}, TOLERANCE))
    return records


def oblique_on_wall(angles_deg=OBLIQUE_ANGLES_DEG, material: Material = ALUMINIUM_OXIDE, radius_m: float = 0.0025,
                    speed_m_s: float = 3.9, restitution: float = 0.98, friction: float = 0.092) -> list[dict]:
    """Test 4: oblique impacts on a rigid wall at a constant speed: tangential restitution
    v_t'/v_t, spin omega' and the contact patch's rebound angle atan((v_t' - omega' R) / v_n'),
    against the rigid-body solution (checked in the gross-sliding regime only)."""
    records = []
    law = _hertz(material, material, restitution, friction)
    wall_law = _hertz(material, RIGID_WALL, restitution, friction)
    m = sphere_mass_kg(radius_m, material.density_kg_m3)
    limit = oblique_sticking_limit_angle_deg(restitution, friction)
    for angle in angles_deg:
        v_n = speed_m_s * math.cos(math.radians(angle))
        duration = damped_hertz_impact(wall_law.effective_modulus_pa, radius_m, m, v_n,
                                       restitution)["contact_duration_s"]
        impact = _on_wall(law, wall_law, radius_m, material.density_kg_m3, speed_m_s, angle, duration)
        v_t = speed_m_s * math.sin(math.radians(angle))
        vx, vz = impact.velocity_m_s[0, 0], impact.velocity_m_s[0, 2]
        spin = impact.angular_velocity_rad_s[0, 1]  # about +y: rolling forward along +x
        measured = {"tangential_restitution": vx / v_t, "angular_velocity_after_rad_s": spin,
                    "rebound_angle_deg": math.degrees(math.atan2(vx - spin * radius_m, vz))}
        sliding = angle > limit
        ref = (oblique_sphere_wall_gross_sliding if sliding else oblique_sphere_wall_rolling_limit)(
            speed_m_s, angle, restitution, friction, radius_m)
        inputs = {"material": material.name, "E_pa": material.young_pa, "nu": material.poisson,
                  "radius_m": radius_m, "density_kg_m3": material.density_kg_m3, "speed_m_s": speed_m_s,
                  "restitution": restitution, "friction": friction, "angle_deg": angle, "wall": "rigid",
                  "sticking_limit_deg": limit, "dt_s": DT_FRACTION * duration}
        records.append(_record(
            f"4 oblique {angle:g} deg ({'sliding' if sliding else 'below limit'})", inputs, measured,
            {k: ref[k] for k in measured}, TOLERANCE if sliding else None,
            None if sliding else f"{BELOW_SLIDING_NOTE} (limit {limit:.2f} deg)"))
    return records


def unequal_pair(m1: Material = GLASS, m2: Material = ALUMINIUM_ALLOY, r1_m: float = 0.010,
                 r2_m: float = 0.005, speed_m_s: float = 1.0) -> list[dict]:
    """Test 7 style: two spheres of different sizes and materials, each at `speed_m_s`
    towards the other, elastic: E* of the two materials, R* = R1 R2 / (R1 + R2), m* likewise."""
    law = _hertz(m1, m2)
    mass1, mass2 = sphere_mass_kg(r1_m, m1.density_kg_m3), sphere_mass_kg(r2_m, m2.density_kg_m3)
    r_star, m_star = r1_m * r2_m / (r1_m + r2_m), mass1 * mass2 / (mass1 + mass2)
    ref = hertz_elastic_impact(law.effective_modulus_pa, r_star, m_star, 2.0 * speed_m_s)
    impact = _pair(law, (r1_m, r2_m), (m1.density_kg_m3, m2.density_kg_m3), (speed_m_s, speed_m_s),
                   ref["contact_duration_s"])
    inputs = {"material": [m1.name, m2.name], "E_pa": [m1.young_pa, m2.young_pa], "nu": [m1.poisson, m2.poisson],
              "radius_m": [r1_m, r2_m], "density_kg_m3": [m1.density_kg_m3, m2.density_kg_m3],
              "speed_m_s": speed_m_s, "relative_speed_m_s": 2.0 * speed_m_s, "restitution": 1.0,
              "effective_modulus_pa": law.effective_modulus_pa, "effective_radius_m": r_star,
              "effective_mass_kg": m_star, "dt_s": DT_FRACTION * ref["contact_duration_s"]}
    return [_record(f"7 unequal spheres, {m1.name}-{m2.name}", inputs, _elastic_quantities(impact),
                    _elastic_reference(ref), TOLERANCE)]


def linear_pair(material: Material = GLASS, radius_m: float = 0.010, speed_m_s: float = 1.0,
                stiffness_n_m: float = 1.0e6, damping_n_s_m: float = 20.0) -> list[dict]:
    """The linear spring-dashpot law, for comparison: a pair, each at `speed_m_s` towards the other."""
    from engine.contact_law import ContactLaw

    m = sphere_mass_kg(radius_m, material.density_kg_m3)
    ref = linear_spring_dashpot_impact(stiffness_n_m, damping_n_s_m, m / 2.0)
    impact = _pair(ContactLaw(stiffness_n_m, damping_n_s_m), (radius_m, radius_m), (material.density_kg_m3,) * 2,
                   (speed_m_s, speed_m_s), ref["contact_duration_s"])
    rebound = impact.velocity_m_s[1, 0] - impact.velocity_m_s[0, 0]
    inputs = {"material": material.name, "E_pa": None, "nu": None,  # the linear law has no moduli
              "radius_m": radius_m, "density_kg_m3": material.density_kg_m3, "speed_m_s": speed_m_s,
              "relative_speed_m_s": 2.0 * speed_m_s, "stiffness_n_m": stiffness_n_m,
              "damping_n_s_m": damping_n_s_m, "dt_s": DT_FRACTION * ref["contact_duration_s"]}
    return [_record("L linear law pair", inputs,
                    {"contact_duration_s": impact.contact_duration_s, "restitution": rebound / (2.0 * speed_m_s)},
                    ref, TOLERANCE)]


SUITE = (elastic_pair, elastic_wall, restitution_on_wall, oblique_on_wall,
         unequal_pair, linear_pair)


def run_all() -> list[dict]:
    """Every test's records, in the order above."""
    return [record for test in SUITE for record in test()]


def all_passed(records: list[dict]) -> bool:
    """True when every record with a tolerance passed (information records do not count)."""
    return all(r["passed"] for r in records if r["tolerance"] is not None)


def verdict(record: dict) -> str:
    """PASS, FAIL, or INFO (no tolerance)."""
    if record["tolerance"] is None:
        return "INFO"
    return "PASS" if record["passed"] else "FAIL"


_SHORT = {"contact_duration_s": "t_c", "max_overlap_m": "d_max", "max_force_n": "F_max", "restitution": "e",
          "tangential_restitution": "e_t", "angular_velocity_after_rad_s": "w", "rebound_angle_deg": "angle"}


def _numbers(values: dict) -> str:
    return " ".join(f"{_SHORT.get(k, k)}={v:.5g}" for k, v in values.items())


def table_lines(records: list[dict]) -> list[str]:
    """One fixed-width line a record: name, measured and analytic values, relative error,
    tolerance, verdict."""
    lines = [f"{'test':<40} {'measured':<56} {'analytic':<56} {'rel.err':>9} {'tol':>5} {'result':>6}"]
    for r in records:
        err = "-" if r["relative_error"] is None else f"{r['relative_error']:.2e}"
        tol = "-" if r["tolerance"] is None else f"{r['tolerance']:g}"
        lines.append(f"{r['name']:<40} {_numbers(r['measured']):<56} {_numbers(r['analytic']):<56} "
                     f"{err:>9} {tol:>5} {verdict(r):>6}")
    return lines


def format_table(records: list[dict]) -> str:
    return "\n".join(table_lines(records))


def print_table(records: list[dict] | None = None) -> None:
    """Print the table of `records` (default: run_all())."""
    print(format_table(run_all() if records is None else records))


if __name__ == "__main__":
    print_table()
