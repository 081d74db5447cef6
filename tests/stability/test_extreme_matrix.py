"""The extreme-case matrix at small size: every case runs within its bounds, is refused, or fails.

Bounds of a run (tests/stability/cases.py, checked independently of the guards): finite
state, overlap below 50% of the smaller radius, no particle beyond a wall by more than
half its radius, energy rise above its running minimum <= 2% + (omega_max dt)^2/2 of M g H + E_kin,0.
"""

import pytest

from tests.stability.cases import Case, run_case

M = dict(dt_fraction=None)
CASES = [
    # stiffness 1e2 .. 1e9 N/m, one sphere onto the floor and a tiny column
    *[Case("one", kn=k, speed_m_s=1.0) for k in (1e2, 1e4, 1e6, 1e9)],
    *[Case("column", kn=k) for k in (1e3, 1e5)],
    # damping 0 .. 10 x critical (10x: t_c/50 is refused, the named dt runs)
    *[Case("two", zeta=z) for z in (0.0, 0.5, 1.0, 3.0)],
    Case("two", zeta=10.0), Case("two", zeta=10.0, dt_over_allowed=0.9, **M),
    # friction 0 .. 10, rolling/torsion on and off
    *[Case("one", mu_t=mu, rolling=ro, torsion=to) for mu in (0.0, 10.0) for ro, to in ((True, True), (False, False))],
    # size ratios 1 .. 10, impact speeds up to 50 m/s
    *[Case("two", size_ratio=s, speed_m_s=v, kn=1e6) for s in (1.0, 10.0) for v in (1.0, 50.0)],
    Case("one", kn=1e9, speed_m_s=50.0),
    # requested dt from t_c/1000 to well above the limit, refused or (forced) failed
    Case("two", dt_fraction=1 / 1000), Case("two", dt_over_allowed=1.0, **M),
    Case("two", dt_over_allowed=5.0, **M), Case("two", dt_over_allowed=5.0, force_dt=True, **M),
]
EXPECTED = {  # cases whose outcome is known in advance
    Case("two", zeta=10.0).label: "refused",
    Case("two", dt_over_allowed=0.9, zeta=10.0, **M).label: "ran",
    Case("two", dt_over_allowed=1.0, **M).label: "ran",
    Case("two", dt_over_allowed=5.0, **M).label: "refused",
    Case("two", dt_over_allowed=5.0, force_dt=True, **M).label: "failed",
    Case("two", dt_fraction=1 / 1000).label: "ran",
    Case("one", kn=1e9, speed_m_s=50.0).label: "ran",
}


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.label)
def test_case_runs_within_bounds_or_is_refused_or_fails(case):
    out = run_case(case)  # a "ran" outcome has passed the bounds inside run_case
    assert out.status in ("ran", "refused", "failed")
    if out.status != "ran":
        assert out.reason
    if case.label in EXPECTED:
        assert out.status == EXPECTED[case.label], out.reason
