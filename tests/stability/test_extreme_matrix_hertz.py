"""The extreme-case matrix under Hertz-Mindlin (issue 26 section 5): stiff moduli, e near 0 and
at 1, nu near 0.5 and at 0, a size ratio of 10, and the requested dt around the limit.

Each case takes its laws and dt by the path a request takes (tests/stability/cases.py:
api_schemas.scene.Contact -> runout.plan.scene_laws / impact_speed_m_s ->
engine.timestep.law_timing, dt = dt_fraction x the Hertz contact duration at the impact
speed, engine.timestep.check_time_step) and ends as the linear matrix's do: ran within the
bounds (checked inside run_case), refused with a reason, or failed by a guard with a reason.
A modulus too stiff to afford at full size is refused by the service's cost limits
(service.cost.exceeded_limits), naming the field and a reduced modulus that fits.
"""

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from api_schemas import SimulationRequest
from service.cost import estimate, exceeded_limits
from service.settings import Settings
from tests.stability.cases import Case, case_radii, glass_request, hertz_laws_and_timing, run_case

HM = dict(law="hertz_mindlin")
EL = dict(mu_s=0.0, rolling=False, torsion=False)  # elastic grains: no friction, rolling, torsion
M = dict(dt_fraction=None)
STEEL_WALL = dict(wall_young_pa=2e11, wall_poisson=0.29, wall_restitution=0.3)

MATRIX = [  # (case, expected outcome); small scenes, r = 5 mm, rho = 2000, dt = t_H/50 unless named
    # stiff and soft moduli, one sphere onto the floor at 1 m/s (v = 50 m/s on glass)
    (Case("one", young_pa=1e4, **HM), "refused"),  # the rolling spring (k_r = 2e3 N/m) limits dt
    (Case("one", young_pa=1e4, rolling=False, torsion=False, **HM), "failed"),  # overlap > 50%
    *[(Case("one", young_pa=e, **HM), "ran") for e in (1e5, 1e7, 1e9, 7e10)],
    (Case("one", young_pa=7e10, speed_m_s=50.0, **HM), "ran"),
    (Case("one", **STEEL_WALL, **HM), "ran"),  # walls of steel: E* of the wall contact ~2x
    # tiny columns (24 spheres): settle, release, collapse; dt at sqrt(2 g H) of the channel
    *[(Case("column", young_pa=e, **HM), "ran") for e in (1e7, 1e9)],
    # restitution near 0 and at 1 (head-on, no gravity; EL: the energy lost is (1 - e^2) 5/9)
    *[(Case("two", restitution=e, **EL, **HM), "ran") for e in (0.01, 0.05, 1.0)],
    (Case("two", restitution=0.01, **HM), "ran"),  # with friction, rolling, torsion
    (Case("one", restitution=1.0, **EL, **HM), "ran"),  # bouncing on the floor under gravity
    (Case("one", restitution=0.05, wall_restitution=1.0, **EL, **HM), "ran"),  # the wall's e acts
    # Poisson's ratio at 0, near 0.5, and 0.5 (outside the contract: refused)
    *[(Case("two", poisson=nu, **HM), "ran") for nu in (0.0, 0.49)],
    (Case("one", poisson=0.49, mu_s=10.0, **HM), "ran"),
    (Case("two", poisson=0.5, **HM), "refused"),
    # size ratio 10 (a small grain against a large one); 50 m/s is far too fast for E = 1e7
    (Case("two", size_ratio=10.0, **HM), "ran"),
    (Case("two", size_ratio=10.0, speed_m_s=50.0, **HM), "failed"),
    (Case("two", size_ratio=10.0, speed_m_s=50.0, young_pa=1e9, **HM), "ran"),
    (Case("column", size_ratio=10.0, radius_m=0.002, **HM), "ran"),
    # the requested dt: at the limit (ran, also elastic and in a column), 5x above it (refused);
    # forced past the refusal: elastic it fails by energy, with e = 0.5 and friction the one
    # coarse collision only loses energy (bounds hold: ran)
    (Case("two", dt_over_allowed=1.0, **M, **HM), "ran"),
    (Case("two", dt_over_allowed=1.0, restitution=1.0, **EL, **M, **HM), "ran"),
    (Case("column", dt_over_allowed=1.0, restitution=1.0, **EL, **M, **HM), "ran"),
    (Case("two", dt_over_allowed=5.0, **M, **HM), "refused"),
    (Case("two", dt_over_allowed=5.0, restitution=1.0, force_dt=True, **EL, **M, **HM), "failed"),
    (Case("two", dt_over_allowed=5.0, force_dt=True, **M, **HM), "ran"),
]
CASES = [case for case, _ in MATRIX]
EXPECTED = {case.label: expected for case, expected in MATRIX}
_OUTCOMES: dict[str, object] = {}


def outcome(case: Case):
    """run_case, once per case in this session (several tests read the same run)."""
    key = repr(case)  # the label leaves out the radius
    if key not in _OUTCOMES:
        _OUTCOMES[key] = run_case(case)
    return _OUTCOMES[key]


def test_every_case_is_distinct():
    assert len(EXPECTED) == len(MATRIX)


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.label)
def test_hertz_case_runs_within_bounds_or_is_refused_or_fails(case):
    out = outcome(case)  # a "ran" outcome has passed the bounds inside run_case
    assert out.status == EXPECTED[case.label], out.reason
    if out.status != "ran":
        assert out.reason
    elif not case.force_dt:
        assert out.dt_s <= 0.4 * out.stable_dt_s * (1 + 1e-12)  # check_time_step's bound held


def test_the_refusals_and_failures_name_their_cause():
    assert "rolling" in outcome(Case("one", young_pa=1e4, **HM)).reason  # the limiting mode
    assert "poisson_ratio" in outcome(Case("two", poisson=0.5, **HM)).reason
    assert outcome(Case("one", young_pa=1e4, rolling=False, torsion=False, **HM)).quantity == "overlap"
    assert outcome(Case("two", size_ratio=10.0, speed_m_s=50.0, **HM)).quantity == "overlap"
    assert "exceeds the stable limit" in outcome(Case("two", dt_over_allowed=5.0, **M, **HM)).reason
    assert outcome(Case("two", dt_over_allowed=5.0, restitution=1.0, force_dt=True, **EL, **M, **HM)).quantity \
        == "energy"


@pytest.mark.parametrize("e", [0.01, 0.05, 1.0])
def test_head_on_the_energy_lost_is_that_of_the_restitution(e):
    """Two equal frictionless spheres head-on at +-v/2, one spinning at v/r: the translation
    (0.25 m v^2 of 0.45 m v^2) loses 1 - e^2, the spin keeps its energy."""
    out = outcome(Case("two", restitution=e, **EL, **HM))
    assert out.energy_change_ratio == pytest.approx(-(1 - e * e) * 5 / 9, abs=0.01)


@pytest.mark.parametrize("case", [Case("two", restitution=1.0, **EL, **HM), Case("one", restitution=1.0, **EL, **HM),
                                  Case("one", restitution=0.05, wall_restitution=1.0, **EL, **HM)],
                         ids=lambda c: c.label)
def test_with_no_damping_the_energy_is_conserved_to_the_guards_tolerance(case):
    out = outcome(case)
    assert out.status == "ran"
    assert out.energy_drift_ratio <= out.energy_tolerance_ratio  # at every check, both ways
    assert abs(out.energy_change_ratio) <= 1e-3  # and at the end, well inside it


def _timing(case: Case):
    rad = case_radii(case, np.random.default_rng(0))
    return hertz_laws_and_timing(case, rad)[2]


@pytest.mark.parametrize("scene, r", [("two", 0.005), ("column", 0.002)])
def test_with_a_size_ratio_of_10_the_time_step_follows_the_smallest_pair(scene, r):
    poly = _timing(Case(scene, size_ratio=10.0, radius_m=r, **HM))
    small = _timing(Case(scene, radius_m=r, **HM))
    large = _timing(Case(scene, radius_m=10 * r, **HM))
    assert poly.reference_time_s == pytest.approx(small.reference_time_s)  # the smallest grains' impact
    assert poly.stable_dt_s <= small.stable_dt_s * (1 + 1e-12)  # partners up to 10 r scanned too
    assert large.reference_time_s == pytest.approx(10 * small.reference_time_s, rel=1e-6)  # t_H ~ r
    assert outcome(Case(scene, size_ratio=10.0, radius_m=r, **HM)).dt_s == pytest.approx(small.reference_time_s / 50)


def test_the_dt_shrinks_as_the_modulus_to_the_minus_two_fifths():
    t = {e: _timing(Case("one", young_pa=e, **HM)).reference_time_s for e in (1e7, 1e9, 7e10)}
    assert t[1e9] / t[1e7] == pytest.approx(100 ** -0.4, rel=0.02)
    assert t[7e10] / t[1e9] == pytest.approx(70 ** -0.4, rel=0.02)


def test_a_modulus_too_stiff_to_afford_is_refused_by_cost_naming_a_reduced_one_that_fits(tmp_path):
    settings = Settings(data_dir=tmp_path / ".runout")
    glass = glass_request(7e10)
    cost = estimate(glass, settings)  # the dt itself is safe (t_H/50): the cost is what refuses
    assert cost.dt_s < 1e-6 and cost.particle_steps > settings.max_particle_steps
    limits = {e.field: e for e in exceeded_limits(glass, cost, settings)}
    assert "scene.contact.hertz_mindlin.young_modulus_pa" in limits, limits
    message = limits["scene.contact.hertz_mindlin.young_modulus_pa"].message
    reduced = float(message.split("reduced modulus of at most ")[1].split(" Pa")[0])
    assert 1e3 < reduced < 7e10
    fits = glass_request(reduced * 0.99)  # the modulus it names is affordable
    fitted = estimate(fits, settings)
    assert not [e for e in exceeded_limits(fits, fitted, settings)
                if e.field == "scene.contact.hertz_mindlin.young_modulus_pa"]
    assert fitted.dt_s / cost.dt_s == pytest.approx((7e10 / (reduced * 0.99)) ** 0.4, rel=0.05)
    assert math.isfinite(fitted.dt_s)


# -- what the matrix found, mended: a declared impact speed below the fall speed is refused;
# a state gone non-finite inside a chunk fails with a reason, not a crash ------------------
LOW_DECLARED_SPEED = dict(impact_speed_m_s=1e-3, restitution=1.0, **EL, **M, **HM)  # the contract's least


def test_an_impact_speed_declared_below_the_fall_speed_is_refused_naming_the_least_one():
    """At 1e-3 m/s the Hertz dt would be 4.7x too large for a column's own impacts (an elastic
    column fails by energy while settling: run_case below, which takes its speed as given)."""
    from pydantic import ValidationError

    body = glass_request().model_dump(mode="json")
    least = math.sqrt(2 * 9.81 * body["scene"]["channel"]["height_m"])
    body["scene"]["contact"]["hertz_mindlin"]["impact_speed_m_s"] = 1e-3
    with pytest.raises(ValidationError) as refused:
        SimulationRequest.model_validate(body)
    (error,) = refused.value.errors()
    assert error["loc"] == ("scene", "contact", "hertz_mindlin", "impact_speed_m_s")
    assert f"{least:.4g} m/s" in error["msg"]
    body["scene"]["contact"]["hertz_mindlin"]["impact_speed_m_s"] = least
    SimulationRequest.model_validate(body)  # the fall speed itself is accepted
    assert run_case(Case("column", dt_over_allowed=1.0, **LOW_DECLARED_SPEED)).status == "failed"  # spared


_CRASH_SCRIPT = """
from tests.stability.cases import Case, run_case
out = run_case(Case("two", speed_m_s=50.0, impact_speed_m_s=1e-3, restitution=1.0, mu_s=0.0, rolling=False,
                    torsion=False, law="hertz_mindlin", dt_fraction=None, dt_over_allowed=1.0))
print("OUTCOME", out.status, out.quantity)
"""


def test_a_blow_up_inside_a_chunk_fails_with_a_reason_not_a_crash():
    """Two elastic spheres head-on at 50 m/s, dt for a declared 1e-3 m/s: the state goes
    non-finite within the first chunk and reaches the neighbour rebuild, whose cell index of a
    NaN position is clamped into its arrays (it wrote outside them: SIGSEGV), so the guards
    fail the run with a reason after the chunk."""
    root = Path(__file__).resolve().parents[2]
    proc = subprocess.run([sys.executable, "-c", _CRASH_SCRIPT], cwd=root, capture_output=True, text=True,
                          timeout=300, env={**os.environ, "PYTHONPATH": str(root)})
    assert proc.returncode == 0, f"rc={proc.returncode}: {proc.stderr[-300:]}"
    assert "OUTCOME failed" in proc.stdout
