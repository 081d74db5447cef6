"""engine/verification/analytic.py, each reference against an independent route: direct
integration of the dimensional equations of motion (written out again here), energy and
momentum balances, a published constant, and the scaling laws of the Hertz problem."""

import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from engine.verification.analytic import (
    HERTZ_DURATION_INTEGRAL,
    damped_hertz_beta,
    damped_hertz_impact,
    hertz_elastic_impact,
    linear_spring_dashpot_impact,
    oblique_sphere_wall_gross_sliding,
    oblique_sphere_wall_rolling_limit,
    oblique_sticking_limit_angle_deg,
)

# glass (the brief's Chung & Ooi Test 1 material): E, nu, density, radius
GLASS_E_PA, GLASS_NU, GLASS_RHO, GLASS_R_M = 4.8e10, 0.2, 2800.0, 0.010
GLASS_M_KG = GLASS_RHO * 4.0 / 3.0 * math.pi * GLASS_R_M**3
GLASS_WALL = (GLASS_E_PA / (1.0 - GLASS_NU**2), GLASS_R_M, GLASS_M_KG)  # sphere on a rigid wall
CASES = [GLASS_WALL, (1.0e8, 2.0e-3, 3.0e-5), (2.1e11, 0.05, 4.0)]  # (E*, R*, m*) glass, soft, steel


def _hertz_reference(e_star, r_star, m_star, speed, beta=0.0, clamp=False):
    """The damped Hertz impact integrated in SI units, with the dissipated work as a third state.

    m* d'' = -F, F = 4/3 E* sqrt(R*) d^(3/2) + c d', c = -2 sqrt(5/6) beta sqrt(2 E* sqrt(R* d) m*).
    """
    k = 4.0 / 3.0 * e_star * math.sqrt(r_star)
    d_scale = (m_star * speed**2 / (e_star * math.sqrt(r_star))) ** 0.4  # dimensional analysis only
    t_scale = d_scale / speed

    def parts(y):
        d = max(y[0], 0.0)
        c = -2.0 * math.sqrt(5.0 / 6.0) * beta * math.sqrt(2.0 * e_star * math.sqrt(r_star * d) * m_star)
        return k * d**1.5, c

    def rhs(_t, y):
        spring, c = parts(y)
        force = spring + c * y[1]
        if clamp:
            force = max(force, 0.0)
        return [y[1], -force / m_star, (force - spring) * y[1]]  # dW/dt = dashpot force * d'

    def out(_t, y):
        return y[0]

    out.terminal, out.direction = True, -1.0
    sol = solve_ivp(rhs, (0.0, 20.0 * t_scale), [0.0, speed, 0.0], method="DOP853", rtol=1e-12,
                    atol=[1e-15 * d_scale, 1e-15 * speed, 1e-15 * m_star * speed**2],
                    events=out, dense_output=True)
    assert sol.status == 1
    t_end = sol.t_events[0][0]
    t = np.linspace(0.0, t_end, 4001)
    d, v, _ = sol.sol(t)
    dd = np.maximum(d, 0.0)
    c = -2.0 * math.sqrt(5.0 / 6.0) * beta * np.sqrt(2.0 * e_star * np.sqrt(r_star * dd) * m_star)
    force = k * dd**1.5 + c * v
    if clamp:
        force = np.maximum(force, 0.0)
    return {
        "restitution": -sol.y_events[0][0][1] / speed,
        "contact_duration_s": t_end,
        "max_overlap_m": d.max(),
        "max_force_n": force.max(),
        "min_force_n": force.min(),
        "dissipated_j": sol.y_events[0][0][2],
    }


# (a) the damped law with e = 1 is the elastic one ------------------------------------------------


@pytest.mark.parametrize("clamp", [False, True])
@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("speed", [0.1, 10.0])
def test_damped_hertz_with_restitution_one_is_elastic(case, speed, clamp):
    elastic = hertz_elastic_impact(*case, speed)
    damped = damped_hertz_impact(*case, speed, 1.0, clamp_attractive_force=clamp)
    assert damped["restitution"] == pytest.approx(1.0, rel=1e-8)
    for key in ("max_overlap_m", "contact_duration_s", "max_force_n"):
        assert damped[key] == pytest.approx(elastic[key], rel=1e-8), key


# (b) the elastic closed forms ------------------------------------------------------------------


def test_duration_integral_by_quadrature():
    # 1 / sqrt(1 - x^(5/2)) = (1 - x)^(-1/2) * sqrt((1 - x) / (1 - x^(5/2))): the algebraic weight
    # takes the end singularity, the rest is smooth (limit 1 / sqrt(5/2) at x = 1)
    def smooth(x):
        return math.sqrt((1.0 - x) / (1.0 - x**2.5)) if x < 1.0 else math.sqrt(0.4)

    value, err = quad(smooth, 0.0, 1.0, weight="alg", wvar=(0.0, -0.5), epsabs=1e-14, epsrel=1e-13)
    assert err < 1e-12
    assert HERTZ_DURATION_INTEGRAL == pytest.approx(value, rel=1e-12)


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("speed", [0.05, 1.0, 20.0])
def test_elastic_hertz_against_energy_ode_and_johnson(case, speed):
    e_star, r_star, m_star = case
    got = hertz_elastic_impact(e_star, r_star, m_star, speed)
    d_max = got["max_overlap_m"]
    # energy: 1/2 m* v^2 = 8/15 E* sqrt(R*) d_max^(5/2)
    assert 8.0 / 15.0 * e_star * math.sqrt(r_star) * d_max**2.5 == pytest.approx(0.5 * m_star * speed**2, rel=1e-13)
    # Johnson (1985) eq. 11.24 prints t_c = 2.87 (m*^2 / (R* E*^2 v))^(1/5), three figures
    johnson = 2.87 * (m_star**2 / (r_star * e_star**2 * speed)) ** 0.2
    assert got["contact_duration_s"] == pytest.approx(johnson, rel=1.5e-3)
    ref = _hertz_reference(e_star, r_star, m_star, speed)
    assert ref["restitution"] == pytest.approx(1.0, rel=1e-9)
    assert got["contact_duration_s"] == pytest.approx(ref["contact_duration_s"], rel=1e-9)
    assert d_max == pytest.approx(ref["max_overlap_m"], rel=1e-7)  # sampled on a grid: flat top
    assert got["max_force_n"] == pytest.approx(ref["max_force_n"], rel=1e-7)


def test_glass_sphere_on_a_wall():
    """Glass, R = 10 mm, 10 m/s on a rigid wall: E* = E / (1 - nu^2) = 5e10 Pa, R* = R, m* = m.

    By hand: m = 2800 * 4/3 pi 1e-6 = 1.1729e-2 kg; 15 m v^2 / (16 E* sqrt R) = 17.593 / 8e10
    = 2.1991e-10; its 2/5 power is 1.3706e-4 m. (Not the 2.9e-5 m the brief guessed.)
    """
    got = hertz_elastic_impact(*GLASS_WALL, 10.0)
    assert GLASS_WALL[0] == pytest.approx(5.0e10, rel=1e-15)
    assert got["max_overlap_m"] == pytest.approx(1.3706e-4, rel=2e-4)
    ref = _hertz_reference(*GLASS_WALL, 10.0)
    assert got["max_overlap_m"] == pytest.approx(ref["max_overlap_m"], rel=1e-7)
    assert got["contact_duration_s"] == pytest.approx(ref["contact_duration_s"], rel=1e-9)
    # F_max = 5/4 m v^2 / d_max (energy and the Hertz law together)
    assert got["max_force_n"] == pytest.approx(1.25 * GLASS_M_KG * 100.0 / got["max_overlap_m"], rel=1e-13)


def test_two_glass_spheres_scale_exactly():
    """Two identical spheres at +-10 m/s (E*/2, R/2, m/2, 20 m/s): m* v^2 / (E* sqrt R*) grows by
    2^(5/2), so the approach doubles while t_c and F_max stay those of the sphere on the wall."""
    wall = hertz_elastic_impact(*GLASS_WALL, 10.0)
    pair = hertz_elastic_impact(GLASS_WALL[0] / 2.0, GLASS_R_M / 2.0, GLASS_M_KG / 2.0, 20.0)
    assert pair["max_overlap_m"] == pytest.approx(2.0 * wall["max_overlap_m"], rel=1e-13)
    assert pair["contact_duration_s"] == pytest.approx(wall["contact_duration_s"], rel=1e-13)
    assert pair["max_force_n"] == pytest.approx(wall["max_force_n"], rel=1e-13)


# (c) the linear spring-dashpot closed forms ------------------------------------------------


@pytest.mark.parametrize("k, g, m", [(2.0e4, 0.0, 0.5), (2.0e4, 30.0, 0.5), (1.0e9, 5.0e2, 1e-4), (3.0, 0.9, 1.0)])
@pytest.mark.parametrize("speed", [0.01, 3.0])
def test_linear_spring_dashpot_against_its_ode(k, g, m, speed):
    got = linear_spring_dashpot_impact(k, g, m)
    t0 = math.sqrt(m / k)

    def out(_t, y):
        return y[0]

    out.terminal, out.direction = True, -1.0
    sol = solve_ivp(lambda _t, y: [y[1], (-k * y[0] - g * y[1]) / m], (0.0, 20.0 * t0), [0.0, speed],
                    method="DOP853", rtol=1e-12, atol=[1e-15 * speed * t0, 1e-15 * speed], events=out)
    assert sol.status == 1
    assert got["contact_duration_s"] == pytest.approx(sol.t_events[0][0], rel=1e-9)
    assert got["restitution"] == pytest.approx(-sol.y_events[0][0][1] / speed, rel=1e-9)


def test_linear_spring_dashpot_refuses_over_damping():
    with pytest.raises(ValueError):
        linear_spring_dashpot_impact(1.0, 2.0, 1.0)  # critical: g^2 = 4 k m


# (d) the damped Hertz law ------------------------------------------------------------------


def test_beta():
    assert damped_hertz_beta(1.0) == 0.0
    for e in (0.05, 0.5, 0.9):
        beta = damped_hertz_beta(e)
        assert -1.0 < beta < 0.0
        # the linear oscillator of damping ratio -beta rebounds at exp(beta pi / sqrt(1 - beta^2)) = e
        assert math.exp(beta * math.pi / math.sqrt(1.0 - beta**2)) == pytest.approx(e, rel=1e-14)


@pytest.mark.parametrize("e", [0.1, 0.5, 0.9])
@pytest.mark.parametrize("clamp", [False, True])
def test_damped_hertz_against_si_integration_and_energy(e, clamp):
    for speed in (0.1, 1.0, 10.0):
        got = damped_hertz_impact(*GLASS_WALL, speed, e, clamp_attractive_force=clamp)
        ref = _hertz_reference(*GLASS_WALL, speed, beta=damped_hertz_beta(e), clamp=clamp)
        assert got["restitution"] == pytest.approx(ref["restitution"], rel=1e-8)
        assert got["contact_duration_s"] == pytest.approx(ref["contact_duration_s"], rel=1e-8)
        assert got["max_overlap_m"] == pytest.approx(ref["max_overlap_m"], rel=1e-6)
        assert got["max_force_n"] == pytest.approx(ref["max_force_n"], rel=1e-6)
        assert got["max_force_n"] >= ref["max_force_n"] * (1.0 - 1e-12)  # a refined max beats a sampled one
        # energy: what the dashpot took is the kinetic energy lost
        kinetic = 0.5 * GLASS_M_KG * speed**2
        assert ref["dissipated_j"] == pytest.approx(kinetic * (1.0 - ref["restitution"] ** 2), rel=1e-8)
        if clamp:
            assert ref["min_force_n"] >= 0.0
        else:
            assert ref["min_force_n"] < 0.0  # the unclamped law pulls near the end of the rebound


@pytest.mark.parametrize("clamp", [False, True])
@pytest.mark.parametrize("e", [0.05, 0.3, 0.7, 0.95])
def test_damped_hertz_restitution_is_speed_independent(e, clamp):
    slow = damped_hertz_impact(*GLASS_WALL, 0.1, e, clamp_attractive_force=clamp)["restitution"]
    fast = damped_hertz_impact(*GLASS_WALL, 10.0, e, clamp_attractive_force=clamp)["restitution"]
    assert fast == pytest.approx(slow, rel=1e-6)
    # the SI integration has no scaling built in: the same property there
    ref_slow = _hertz_reference(*GLASS_WALL, 0.1, beta=damped_hertz_beta(e), clamp=clamp)["restitution"]
    ref_fast = _hertz_reference(*GLASS_WALL, 10.0, beta=damped_hertz_beta(e), clamp=clamp)["restitution"]
    assert ref_fast == pytest.approx(ref_slow, rel=1e-6)


def test_damped_hertz_restitution_is_monotonic_in_the_input():
    inputs = [0.05, 0.1, 0.3, 0.5, 0.7, 0.9, 0.99, 1.0]
    for clamp in (False, True):
        out = [damped_hertz_impact(*GLASS_WALL, 1.0, e, clamp_attractive_force=clamp)["restitution"] for e in inputs]
        assert all(b > a for a, b in zip(out, out[1:])), (clamp, out)
        assert all(0.0 < r <= 1.0 + 1e-9 for r in out)


@pytest.mark.parametrize("e", [0.05, 0.3, 0.7, 0.95])
def test_unclamped_damped_hertz_returns_the_input_restitution(e):
    """With z = d^(5/4) the phase curve w(z) of the law is that of a linear oscillator of damping
    ratio -beta, whose rebound ratio is e exactly; the clamped law dissipates less (Thornton 2013)."""
    unclamped = damped_hertz_impact(*GLASS_WALL, 1.0, e)
    clamped = damped_hertz_impact(*GLASS_WALL, 1.0, e, clamp_attractive_force=True)
    assert unclamped["restitution"] == pytest.approx(e, rel=1e-8)
    assert clamped["restitution"] > e * (1.0 + 1e-4)
    # the two laws agree up to the moment the unclamped force turns attractive
    assert clamped["max_overlap_m"] == pytest.approx(unclamped["max_overlap_m"], rel=1e-10)
    assert clamped["max_force_n"] == pytest.approx(unclamped["max_force_n"], rel=1e-10)
    # ... and the Hertz law's duration is not the linear law's: it grows with damping
    elastic = hertz_elastic_impact(*GLASS_WALL, 1.0)
    assert unclamped["contact_duration_s"] > elastic["contact_duration_s"] * (1.0 + 1e-4)


# (e) the oblique rigid-body impact ---------------------------------------------------------


def _routh(speed, angle_deg, e, mu, radius):
    """Routh's method with the normal impulse p (per unit mass) as the clock: dv_n/dp = 1,
    dv_t/dp = -mu, d(omega)/dp = mu R m / I while the contact point slips forward, until
    p = (1 + e) v_n (Poisson); once the slip is zero it stays zero (rigid sticking)."""
    theta = math.radians(angle_deg)
    v_t, v_n = speed * math.sin(theta), speed * math.cos(theta)
    inertia = 0.4 * radius**2  # I / m
    p_end = (1.0 + e) * v_n

    def rhs(_p, y):
        return [-mu, mu * radius / inertia]

    def stuck(_p, y):
        return y[0] - y[1] * radius

    stuck.terminal, stuck.direction = True, -1.0
    sol = solve_ivp(rhs, (0.0, p_end), [v_t, 0.0], method="RK45", rtol=1e-12, atol=1e-14 * speed,
                    events=stuck)
    v_t_after, omega = sol.y[:, -1]
    if sol.status == 1:  # sticking: the rest of the impulse keeps v_t = omega R, which conserves
        v_t_after, omega = sol.y_events[0][0]  # angular momentum about the contact point with no
        # further friction needed once the sphere rolls on a rigid wall
    return v_t, v_n, float(v_t_after), float(omega), e * v_n


@pytest.mark.parametrize("mu, e", [(0.092, 0.98), (0.3, 0.5), (0.0, 0.9)])
def test_oblique_impact_against_routh_and_momentum(mu, e):
    m, radius, speed = 0.37, 0.0025, 3.9
    limit = oblique_sticking_limit_angle_deg(e, mu)
    assert math.tan(math.radians(limit)) == pytest.approx(3.5 * mu * (1.0 + e), rel=1e-14)
    for angle in (0.0, 2.0, 10.0, 25.0, 45.0, 60.0, 85.0):
        sliding = angle >= limit
        fn = oblique_sphere_wall_gross_sliding if sliding else oblique_sphere_wall_rolling_limit
        got = fn(speed, angle, e, mu, radius)
        assert got["regime"] == ("gross_sliding" if sliding else "rolling")
        v_t, v_n, v_t_after, omega, v_n_after = _routh(speed, angle, e, mu, radius)
        assert got["tangential_velocity_after_m_s"] == pytest.approx(v_t_after, rel=1e-9, abs=1e-12)
        assert got["angular_velocity_after_rad_s"] == pytest.approx(omega, rel=1e-9, abs=1e-9)
        assert got["normal_velocity_after_m_s"] == pytest.approx(v_n_after, rel=1e-14)
        # momentum: normal impulse m (1 + e) v_n; Coulomb while sliding: |J_t| <= mu J_n
        j_n = m * (got["normal_velocity_after_m_s"] + v_n)
        j_t = m * (v_t - got["tangential_velocity_after_m_s"])
        assert j_n == pytest.approx(m * (1.0 + e) * v_n, rel=1e-14)
        assert 0.0 <= j_t <= mu * j_n * (1.0 + 1e-12) + 1e-15
        if sliding:
            assert j_t == pytest.approx(mu * j_n, rel=1e-12, abs=1e-15)
        # angular momentum about the contact point: m R v_t (no initial spin) = m R v_t' + I omega'
        l_before = m * radius * v_t
        l_after = m * radius * got["tangential_velocity_after_m_s"] + 0.4 * m * radius**2 * got["angular_velocity_after_rad_s"]
        assert l_after == pytest.approx(l_before, rel=1e-13, abs=1e-18)
        # kinetic energy never grows
        ke_after = 0.5 * m * (got["tangential_velocity_after_m_s"] ** 2 + got["normal_velocity_after_m_s"] ** 2) \
            + 0.5 * 0.4 * m * radius**2 * got["angular_velocity_after_rad_s"] ** 2
        assert ke_after <= 0.5 * m * speed**2 * (1.0 + 1e-14)
        # Chung & Ooi's definitions
        slip = got["tangential_velocity_after_m_s"] - radius * got["angular_velocity_after_rad_s"]
        assert got["contact_point_tangential_velocity_after_m_s"] == pytest.approx(slip, abs=1e-12)
        assert slip >= -1e-12
        assert got["rebound_angle_deg"] == pytest.approx(
            math.degrees(math.atan2(slip, got["normal_velocity_after_m_s"])), abs=1e-9)
        if v_t > 0.0:
            assert got["tangential_restitution"] == pytest.approx(got["tangential_velocity_after_m_s"] / v_t, rel=1e-14)


def test_oblique_regimes_meet_at_the_limit_and_refuse_the_wrong_side():
    mu, e, radius, speed = 0.092, 0.98, 0.0025, 3.9
    limit = oblique_sticking_limit_angle_deg(e, mu)
    slide = oblique_sphere_wall_gross_sliding(speed, limit, e, mu, radius)
    roll = oblique_sphere_wall_rolling_limit(speed, limit, e, mu, radius)
    for key in ("tangential_velocity_after_m_s", "angular_velocity_after_rad_s", "tangential_restitution"):
        assert slide[key] == pytest.approx(roll[key], rel=1e-9), key
    assert slide["rebound_angle_deg"] == pytest.approx(0.0, abs=1e-8)
    assert roll["tangential_restitution"] == pytest.approx(5.0 / 7.0, rel=1e-14)
    with pytest.raises(ValueError):
        oblique_sphere_wall_gross_sliding(speed, 0.5 * limit, e, mu, radius)
    with pytest.raises(ValueError):
        oblique_sphere_wall_gross_sliding(speed, limit - 1e-3, e, mu, radius)
    with pytest.raises(ValueError):
        oblique_sphere_wall_rolling_limit(speed, limit + 1e-3, e, mu, radius)
    with pytest.raises(ValueError):
        oblique_sphere_wall_rolling_limit(speed, 2.0 * limit, e, mu, radius)
    # gross sliding in closed form: e_t = 1 - mu (1 + e) / tan(angle)
    far = oblique_sphere_wall_gross_sliding(speed, 60.0, e, mu, radius)
    assert far["tangential_restitution"] == pytest.approx(1.0 - mu * (1.0 + e) / math.tan(math.radians(60.0)), rel=1e-13)
