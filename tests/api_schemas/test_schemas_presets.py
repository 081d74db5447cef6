"""Presets: the seed's four cases, faithful to the paper and to the issue-4 example."""

from __future__ import annotations

import json
import math

import pytest
from pydantic import ValidationError

from api_schemas import PRESET_DESCRIPTIONS, PRESETS, SimulationRequest, get_preset, preset_names

NAMES = ["paper-mono-a1.1", "paper-poly-a1.1", "paper-mono-a2.2", "paper-poly-a2.2"]
#: Presets that restate a seed case in other terms (issue 26), after the seed's four.
VARIANTS = ["paper-mono-a1.1-restitution"]
#: Presets of the seed's column under another law (issue 26): no paper values of their own.
OTHER_LAWS = ["paper-mono-a1.1-hertz"]
#: The bench-test scene kinds' presets (issue 27), after the columns.
BENCH = ["heap-lift-a1", "hopper-flat", "drum-rolling", "silo-chute", "paper-mono-a1.1-mesh"]


def test_names_in_the_seed_order():
    assert preset_names() == NAMES + VARIANTS + OTHER_LAWS + BENCH
    assert set(PRESET_DESCRIPTIONS) == set(NAMES + VARIANTS + OTHER_LAWS + BENCH)
    assert all(d and "\n" not in d for d in PRESET_DESCRIPTIONS.values())


@pytest.mark.parametrize("name", NAMES + OTHER_LAWS + BENCH)
def test_round_trip_through_json_unchanged(name):
    preset = get_preset(name)
    text = json.dumps(preset.as_json())
    assert SimulationRequest.model_validate(json.loads(text)) == preset
    assert SimulationRequest.model_validate_json(preset.model_dump_json()) == preset
    assert json.loads(text) == SimulationRequest.model_validate_json(text).as_json()


def test_mono_a11_is_the_issue_4_example(body):
    preset = get_preset("paper-mono-a1.1").as_json()
    example = SimulationRequest.model_validate(body).as_json()
    assert preset["run"].pop("output_interval_s") == 0.02
    assert example["run"].pop("output_interval_s") == 0.05
    assert preset == example


@pytest.mark.parametrize("name, count, polydisperse, paper_mass_kg", [
    ("paper-mono-a1.1", 500, False, 4.189),
    ("paper-poly-a1.1", 405, True, 4.245),
    ("paper-mono-a2.2", 1000, False, 8.378),
    ("paper-poly-a2.2", 809, True, 8.4806),
])
def test_seed_cases(name, count, polydisperse, paper_mass_kg):
    scene = get_preset(name).scene
    assert scene.particles.count == count
    psd = scene.particles.psd
    if polydisperse:
        assert (psd.kind, psd.radius_m, psd.cumulative_fraction, psd.basis) == (
            "table", [5e-3, 1.5e-2], [0.0, 1.0], "number")
    else:
        assert (psd.kind, psd.radius_m) == ("monodisperse", 0.01)
    # Expected mass N rho 4/3 pi E[r^3] against the paper's (a random sample when polydisperse).
    mass_kg = count * 2000.0 * scene.particles.mean_particle_volume_m3()
    assert mass_kg == pytest.approx(paper_mass_kg, rel=0.01)
    contact = scene.contact
    assert (contact.normal.stiffness_n_m, contact.normal.damping_n_s_m) == (2e4, 0.5)
    assert (contact.tangential.stiffness_n_m, contact.tangential.damping_n_s_m, contact.tangential.friction) == (2e3, 0.1, 0.5)
    for mode in (contact.rolling, contact.torsion):
        assert (mode.stiffness_n_m, mode.damping_n_s_m, mode.friction) == (2e3, 0.1, 0.05)
    assert contact.walls is None
    assert math.isclose(scene.gravity_m_s2, 9.81)


def test_shared_run_control():
    for preset in (PRESETS[name] for name in NAMES + VARIANTS + OTHER_LAWS):
        run = preset.run
        assert (run.end_time_s, run.dt_fraction_of_tc, run.seed, run.dt_s) == (2.5, 0.02, 1, None)
        assert preset.outputs == ["runout", "profiles", "fields", "peaks"]
        channel = preset.scene.channel
        assert (channel.length_m, channel.width_m, channel.height_m, channel.reservoir_length_m) == (
            2.15, 0.15, 0.35, 0.15)


def test_unknown_preset_names_the_known_ones():
    with pytest.raises(KeyError) as info:
        get_preset("paper-mono-a3.3")
    assert "paper-mono-a3.3" in str(info.value) and all(n in str(info.value) for n in NAMES)


def test_presets_cannot_be_changed_in_place():
    with pytest.raises(ValidationError):
        get_preset("paper-mono-a1.1").scene.particles.count = 7


def test_schema_carries_the_four_cases_as_examples():
    examples = SimulationRequest.model_json_schema()["examples"]
    assert len(examples) == 4 + len(VARIANTS) + len(OTHER_LAWS) + len(BENCH)
    assert [SimulationRequest.model_validate(e) for e in examples] == [get_preset(n) for n in
                                                                        NAMES + VARIANTS + OTHER_LAWS + BENCH]
    assert SimulationRequest.model_json_schema()["additionalProperties"] is False
