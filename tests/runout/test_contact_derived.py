"""The contact law as the engine runs it (issue 26): existing requests keep their engine
constants bit for bit, a law given as restitution and collision time is derived on the
stated reference mass, result.json's contact.derived says what ran, and a law whose ratios
leave the physical range gets a warning."""

from __future__ import annotations

import math

import numpy as np
import pytest

from api_schemas import PRESETS, RunResult, SimulationRequest, get_preset
from api_schemas.presets import PRESET_VARIANTS, TABLE1_COLLISION_TIME_S, TABLE1_RESTITUTION
from engine import psd as psd_mod
from engine.contact_law import ContactLaw, FrictionSpring
from runout.pipeline import run_request
from runout.plan import RequestNotRunnable, engine_psd, plan, scene_laws
from runout.summary import FRICTION_STIFFNESS_RATIO_BAND, contact_law_warnings, derived_contact

from .scenes import tiny

# The engine constants and time steps of the seed's presets as the code before issue 26 made
# them (git HEAD at the time, runout.plan.scene_laws and plan), as float.hex.
TABLE1_LAW = ["0x1.3880000000000p+14", "0x1.0000000000000p-1",
              "0x1.f400000000000p+10", "0x1.999999999999ap-4", "0x1.0000000000000p-1",
              "0x1.f400000000000p+10", "0x1.999999999999ap-4", "0x1.999999999999ap-5",
              "0x1.f400000000000p+10", "0x1.999999999999ap-4", "0x1.999999999999ap-5"]
MONO = {"dt": "0x1.e29aaf606da87p-16", "settle_dt": "0x1.e29aaf606da87p-15", "tc": "0x1.7908d90355ab9p-10",
        "stable": "0x1.d2f2aecb78d6ep-11"}
POLY = {"dt": "0x1.5625e0e1e97cdp-17", "settle_dt": "0x1.5625e0e1e97cdp-16", "tc": "0x1.0b4d97b07e698p-11",
        "stable": "0x1.3a1ed33784a32p-12"}
BEFORE = {"paper-mono-a1.1": (500, MONO), "paper-poly-a1.1": (405, POLY),
          "paper-mono-a2.2": (1000, MONO), "paper-poly-a2.2": (809, POLY)}


@pytest.mark.parametrize("name", list(BEFORE))
def test_every_existing_preset_keeps_its_engine_constants_bit_for_bit(name):
    request = get_preset(name)
    law, wall_law = scene_laws(request)
    assert [float(x).hex() for x in law.as_array()] == TABLE1_LAW
    assert wall_law is None
    count, timing = BEFORE[name]
    the_plan = plan(request)
    assert the_plan.particle_count == count
    assert (the_plan.dt_s.hex(), the_plan.settle_dt_s.hex()) == (timing["dt"], timing["settle_dt"])
    assert the_plan.timing.collision_time_s.hex() == timing["tc"]
    assert the_plan.timing.stable_dt_s.hex() == timing["stable"]


def test_the_table_psd_draws_the_same_radii():
    import hashlib

    for name, digest in (("paper-poly-a1.1", "9a50005dd259367d"), ("paper-poly-a2.2", "13babd3cf601f4af")):
        request = get_preset(name)
        radii = psd_mod.sample_radii(engine_psd(request.scene.particles.psd), plan(request).particle_count,
                                     np.random.default_rng(1))
        assert hashlib.sha256(radii.tobytes()).hexdigest()[:16] == digest


@pytest.mark.parametrize("k_n, gamma_n, walls", [
    (2e4, 0.5, None), (1.234567e7, 0.0, None), (3.0, 1e-3, {"normal": {"stiffness_n_m": 1e5, "damping_n_s_m": 1.0}}),
    (19999.999999999996, 0.30000000000000004, {"normal": {"stiffness_n_m": 7.1, "damping_n_s_m": 0.1 + 0.2},
                                                "tangential": {"stiffness_n_m": 1e3, "damping_n_s_m": 0.0, "friction": 0.3}}),
])
def test_raw_constants_reach_the_engine_as_given(k_n, gamma_n, walls):
    body = tiny()
    body["scene"]["contact"]["normal"] = {"stiffness_n_m": k_n, "damping_n_s_m": gamma_n}
    if walls is not None:
        body["scene"]["contact"]["walls"] = walls
    request = SimulationRequest.model_validate(body)
    law, wall_law = scene_laws(request)
    c = request.scene.contact
    spring = lambda b: FrictionSpring() if b is None else FrictionSpring(b.stiffness_n_m, b.damping_n_s_m, b.friction)  # noqa: E731
    expect = ContactLaw(k_n, gamma_n, spring(c.tangential), spring(c.rolling), spring(c.torsion))
    assert law.as_array().tobytes() == expect.as_array().tobytes()
    if walls is None:
        assert wall_law is None
    else:
        w = c.walls
        expect_w = ContactLaw(w.normal.stiffness_n_m, w.normal.damping_n_s_m, spring(w.tangential),
                              spring(w.rolling), spring(w.torsion))
        assert wall_law.as_array().tobytes() == expect_w.as_array().tobytes()


def test_the_restitution_preset_is_table_1_within_one_double():
    raw, designer = get_preset("paper-mono-a1.1"), get_preset("paper-mono-a1.1-restitution")
    assert PRESET_VARIANTS["paper-mono-a1.1-restitution"] == "paper-mono-a1.1"
    assert designer.scene.contact.normal.form == "restitution_collision_time"
    (law, _), (law_r, wall_r) = scene_laws(raw), scene_laws(designer)
    assert wall_r is None
    assert law_r.normal_damping_n_s_m.hex() == law.normal_damping_n_s_m.hex() == (0.5).hex()
    assert law_r.normal_stiffness_n_m == math.nextafter(2e4, 0.0)  # one double (3.6e-12 N/m) below
    assert law_r.as_array()[2:].tobytes() == law.as_array()[2:].tobytes()  # friction modes as given
    p, p_r = plan(raw), plan(designer)
    assert (p_r.dt_s.hex(), p_r.settle_dt_s.hex()) == (p.dt_s.hex(), p.settle_dt_s.hex())  # the same steps
    assert p_r.timing.collision_time_s == TABLE1_COLLISION_TIME_S  # the requested t_c is the reference time
    assert p_r.particle_count == p.particle_count
    # everything else of the scene is the seed case's
    a, b = raw.as_json(), designer.as_json()
    del a["scene"]["contact"]["normal"], b["scene"]["contact"]["normal"]
    assert a == b


def test_derived_block_of_a_raw_law_and_of_the_polydisperse_pairs():
    derived = derived_contact(get_preset("paper-poly-a1.1"))
    pp, pw = derived["particle_particle"], derived["particle_wall"]
    assert pp["given_as"] == pw["given_as"] == "stiffness_damping"
    assert (pp["stiffness_n_m"], pp["damping_n_s_m"], pp["reference_effective_mass_kg"]) == (2e4, 0.5, None)
    assert pp["tangential"] == {"stiffness_n_m": 2e3, "damping_n_s_m": 0.1, "friction": 0.5}
    assert pp["rolling"] == pp["torsion"] == {"stiffness_n_m": 2e3, "damping_n_s_m": 0.1, "friction": 0.05}
    radii = [pp["pairs"][k]["radius_m"] for k in ("smallest", "median", "largest")]
    assert radii[0] == 5e-3 and radii[2] == 1.5e-2 and 5e-3 < radii[1] < 1.5e-2
    stats = psd_mod.psd_statistics(engine_psd(get_preset("paper-poly-a1.1").scene.particles.psd))
    assert radii[1] == 0.5 * stats.d50_m  # the mass-median grain
    # reference/contact-law.md: the smallest pair 5.10e-4 s and 0.784; heavier pairs longer and bouncier
    small = pp["pairs"]["smallest"]
    assert small["collision_time_s"] == pytest.approx(5.10e-4, rel=2e-3) and small["restitution"] == pytest.approx(0.784, abs=1e-3)
    e = [pp["pairs"][k]["restitution"] for k in ("smallest", "median", "largest")]
    t = [pp["pairs"][k]["collision_time_s"] for k in ("smallest", "median", "largest")]
    assert e == sorted(e) and t == sorted(t)
    # a wall pair: the grain's own mass (the seed's 2.034e-3 s and 0.941 at R = 0.01 m)
    mono_wall = derived_contact(get_preset("paper-mono-a1.1"))["particle_wall"]["pairs"]["median"]
    assert mono_wall["collision_time_s"] == pytest.approx(2.034e-3, rel=5e-4)
    assert mono_wall["restitution"] == pytest.approx(0.941, abs=5e-4)
    assert pw["pairs"]["smallest"]["effective_mass_kg"] == 2.0 * small["effective_mass_kg"]


def test_a_wall_law_given_as_restitution_is_derived_on_the_grains_own_mass():
    body = get_preset("paper-poly-a1.1").as_json()
    body["scene"]["contact"]["walls"] = {"normal": {"restitution": 0.6, "collision_time_s": 4e-4},
                                         "tangential": {"stiffness_n_m": 2e3, "damping_n_s_m": 0.1, "friction": 0.3}}
    body["scene"]["contact"]["normal"] = {"restitution": 0.8, "stiffness_n_m": 2e4}
    request = SimulationRequest.model_validate(body)
    derived = derived_contact(request)
    pp, pw = derived["particle_particle"], derived["particle_wall"]
    m_min = 4.0 / 3.0 * math.pi * 5e-3**3 * 2000.0
    assert pp["given_as"] == "restitution_stiffness" and pp["reference_effective_mass_kg"] == 0.5 * m_min
    assert pw["given_as"] == "restitution_collision_time" and pw["reference_effective_mass_kg"] == m_min
    assert pp["stiffness_n_m"] == 2e4
    assert pp["pairs"]["smallest"]["restitution"] == pytest.approx(0.8, rel=1e-14)
    assert pw["pairs"]["smallest"]["restitution"] == pytest.approx(0.6, rel=1e-14)
    assert pw["pairs"]["smallest"]["collision_time_s"] == pytest.approx(4e-4, rel=1e-14)
    assert pw["tangential"]["friction"] == 0.3 and pw["rolling"] is None
    law, wall_law = scene_laws(request)
    assert (wall_law.normal_stiffness_n_m, wall_law.normal_damping_n_s_m) == (pw["stiffness_n_m"], pw["damping_n_s_m"])
    assert (law.normal_stiffness_n_m, law.normal_damping_n_s_m) == (pp["stiffness_n_m"], pp["damping_n_s_m"])


def test_a_law_given_as_restitution_follows_the_psds_smallest_grain():
    """Derived on m_min / 2: e and t_c hold for the smallest pair, and the lognormal PSD's
    smallest grain is its lower truncation."""
    body = tiny()
    body["scene"]["particles"] = {"psd": {"kind": "lognormal", "d50_m": 0.006, "sigma_g": 1.3, "basis": "mass"},
                                  "count": 80}
    body["scene"]["contact"]["normal"] = {"restitution": 0.5, "collision_time_s": 2e-4}
    request = SimulationRequest.model_validate(body)
    pairs = derived_contact(request)["particle_particle"]["pairs"]
    assert pairs["smallest"]["radius_m"] == request.scene.particles.psd.min_radius_m
    assert pairs["smallest"]["restitution"] == pytest.approx(0.5, rel=1e-14)
    assert pairs["smallest"]["collision_time_s"] == pytest.approx(2e-4, rel=1e-14)
    assert pairs["median"]["restitution"] > 0.5 and pairs["largest"]["collision_time_s"] > 2e-4
    assert plan(request).timing.collision_time_s == pytest.approx(2e-4, rel=1e-14)


@pytest.mark.parametrize("normal, field, heavy", [
    ({"restitution": 0.001, "collision_time_s": 1e-7}, "scene.contact.normal.collision_time_s", False),  # k_n > 1e10
    ({"restitution": 0.9, "collision_time_s": 0.5}, "scene.contact.normal.collision_time_s", False),  # k_n < 1 N/m
    # gamma_n is below critical, 2 sqrt(k_n m_eff): above 1e6 N s/m only for grains of 100 kg
    ({"restitution": 1e-6, "stiffness_n_m": 1e10}, "scene.contact.normal.restitution", True),
])
def test_derived_constants_outside_the_raw_ranges_are_refused_naming_the_field(normal, field, heavy):
    body = get_preset("paper-mono-a1.1").as_json()
    body["scene"]["contact"]["normal"] = normal
    if heavy:  # 10 spheres of R = 0.1 m at 25000 kg/m^3 (105 kg each) in a 1 m channel
        body["scene"]["channel"] = {"length_m": 3.0, "width_m": 1.0, "height_m": 2.0, "reservoir_length_m": 1.0}
        body["scene"]["material"]["density_kg_m3"] = 25000.0
        body["scene"]["particles"] = {"psd": {"kind": "monodisperse", "radius_m": 0.1}, "count": 10}
    with pytest.raises(RequestNotRunnable) as info:
        plan(SimulationRequest.model_validate(body))
    assert info.value.field == field and "allowed [" in str(info.value)


# --- warnings ---------------------------------------------------------------------------

def _warnings(normal: dict, walls: dict | None = None, preset: str = "paper-mono-a1.1") -> list[str]:
    body = get_preset(preset).as_json()
    body["scene"]["contact"]["normal"] = normal
    if walls is not None:
        body["scene"]["contact"]["walls"] = walls
    request = SimulationRequest.model_validate(body)
    return contact_law_warnings(request, derived_contact(request))


@pytest.mark.parametrize("name", list(PRESETS))
def test_the_presets_get_no_contact_law_warning(name):
    request = get_preset(name)
    assert contact_law_warnings(request, derived_contact(request)) == []


def test_the_issues_stiff_normal_law_is_called_almost_frictionless():
    # issue 26: k_n x100, gamma_n x10, k_t = k_r = 2e3 N/m: a 0.35 m run-out became 1.91 m
    [warning] = _warnings({"stiffness_n_m": 2e6, "damping_n_s_m": 5.0})
    assert "scene.contact.tangential.stiffness_n_m / k_n" in warning and "= 0.001" in warning
    assert "almost without sliding friction, rolling resistance and torsion resistance" in warning
    assert f"[{FRICTION_STIFFNESS_RATIO_BAND[0]:g}, {FRICTION_STIFFNESS_RATIO_BAND[1]:g}]" in warning


def test_a_friction_spring_stiffer_than_the_normal_one_is_named():
    [warning] = _warnings({"stiffness_n_m": 1e3, "damping_n_s_m": 0.1})
    assert "= 2, outside" in warning and "stiffer than elastic spheres allow" in warning


def test_an_over_damped_law_and_a_dead_one():
    over = _warnings({"stiffness_n_m": 2e4, "damping_n_s_m": 50.0})
    assert len(over) == 2 and all("over-damped" in w for w in over)
    assert "particle-particle contact of the smallest, median, largest grains" in over[0]
    assert "particle-wall" in over[1] and "scene.contact.normal" in over[1]
    dead = _warnings({"stiffness_n_m": 2e4, "damping_n_s_m": 16.0})
    assert any("rebound with e = 0.00351, below 0.1" in w for w in dead)


def test_a_wide_psd_given_as_restitution_says_its_median_grains_bounce_more():
    body = get_preset("paper-mono-a1.1").as_json()
    body["scene"]["particles"] = {"psd": {"kind": "lognormal", "d50_m": 0.006, "sigma_g": 1.5, "basis": "mass"},
                                  "total_mass_kg": 4.189}
    body["scene"]["contact"]["normal"] = {"restitution": 0.5, "collision_time_s": 1e-4}
    request = SimulationRequest.model_validate(body)
    [warning] = contact_law_warnings(request, derived_contact(request))
    assert "gives e = 0.5 to the reference pair" in warning and "rebound with e = 0.848" in warning
    body["scene"]["particles"]["psd"]["sigma_g"] = 1.05  # narrow: the sizes bounce alike
    request = SimulationRequest.model_validate(body)
    assert not [w for w in contact_law_warnings(request, derived_contact(request)) if "reference pair" in w]


def test_a_wall_law_of_its_own_is_checked_on_its_own():
    walls = {"normal": {"stiffness_n_m": 2e6, "damping_n_s_m": 5.0},
             "tangential": {"stiffness_n_m": 2e3, "damping_n_s_m": 0.1, "friction": 0.5}}
    [warning] = _warnings({"stiffness_n_m": 2e4, "damping_n_s_m": 0.5}, walls)
    assert warning.startswith("contact law: scene.contact.walls.tangential.stiffness_n_m / k_n")


# --- a real run: both presets, result.json -------------------------------------------------

def _short(name: str, **run) -> SimulationRequest:
    body = get_preset(name).as_json()
    body["run"].update({"end_time_s": 0.05, "output_interval_s": 0.025, **run})
    body["outputs"] = ["runout"]
    return SimulationRequest.model_validate(body)


def test_result_json_carries_the_constants_the_engine_used(tmp_path):
    results = {}
    for name in ("paper-mono-a1.1", "paper-mono-a1.1-restitution"):
        results[name] = run_request(_short(name), tmp_path / name)
        RunResult.model_validate(results[name])
    raw, designer = (results[n]["contact"] for n in ("paper-mono-a1.1", "paper-mono-a1.1-restitution"))
    assert raw["derived"]["particle_particle"]["stiffness_n_m"] == 2e4
    assert designer["derived"]["particle_particle"]["stiffness_n_m"] == math.nextafter(2e4, 0.0)
    for block in ("particle_particle", "particle_wall"):
        a, b = raw["derived"][block], designer["derived"][block]
        assert a["damping_n_s_m"] == b["damping_n_s_m"] == 0.5
        assert [a[m] for m in ("tangential", "rolling", "torsion")] == [b[m] for m in ("tangential", "rolling", "torsion")]
    assert designer["derived"]["particle_particle"]["given_as"] == "restitution_collision_time"
    smallest = designer["derived"]["particle_particle"]["pairs"]["smallest"]
    assert smallest["restitution"] == pytest.approx(TABLE1_RESTITUTION, rel=1e-15)
    assert smallest["collision_time_s"] == pytest.approx(TABLE1_COLLISION_TIME_S, rel=1e-15)
    assert raw["collision_time_s"] == designer["collision_time_s"] == TABLE1_COLLISION_TIME_S
    assert results["paper-mono-a1.1"]["numerics"]["dt_s"] == results["paper-mono-a1.1-restitution"]["numerics"]["dt_s"]
    assert not [w for r in results.values() for w in r["warnings"] if w.startswith("contact law")]


def test_an_analytic_psd_column_runs_end_to_end(tmp_path):
    body = tiny(outputs=["runout"])
    body["scene"]["particles"] = {"psd": {"kind": "rosin_rammler", "d63_m": 0.007, "spread_n": 4.0, "basis": "mass"},
                                  "total_mass_kg": 0.03}
    body["scene"]["contact"]["normal"] = {"restitution": 0.7, "collision_time_s": 2e-4}
    body["run"].update(end_time_s=0.05, output_interval_s=0.025)
    request = SimulationRequest.model_validate(body)
    result = run_request(request, tmp_path)
    RunResult.model_validate(result)
    psd = result["column"]["psd"]
    block = request.scene.particles.psd
    assert 2 * block.min_radius_m <= 2 * psd["min_radius_m"] and psd["max_radius_m"] <= block.max_radius_m
    assert result["column"]["particle_count"] == plan(request).particle_count
    assert result["contact"]["collision_time_s"] == pytest.approx(2e-4, rel=1e-14)


@pytest.mark.slow
def test_the_restitution_preset_gives_the_seed_cases_run_out_within_the_seed_spread(tmp_path):
    """k_n one double apart is a different packing (chaos), as another seed is: over seeds
    1-3 the two presets' mean run-out agree within 3 standard errors and within the seed
    spread docs/accuracy.md gives (12-39 mm). Measured over 6 seeds: 0.4070 +- 0.0142 m and
    0.4061 +- 0.0114 m (docs/contact-laws.md)."""
    run_outs = {}
    for name in ("paper-mono-a1.1", "paper-mono-a1.1-restitution"):
        run_outs[name] = np.array([run_request(_short(name, end_time_s=2.5, output_interval_s=0.1, seed=seed),
                                               tmp_path / f"{name}-{seed}", write_files=False)["runout"]["final_m"]
                                   for seed in (1, 2, 3)])
    a, b = run_outs["paper-mono-a1.1"], run_outs["paper-mono-a1.1-restitution"]
    standard_error = math.sqrt(a.var(ddof=1) / a.size + b.var(ddof=1) / b.size)
    assert abs(a.mean() - b.mean()) <= 3.0 * standard_error
    assert abs(a.mean() - b.mean()) <= 0.039
    assert np.all(np.abs(a - b) <= 3 * 0.039)
