"""A PSD table in percent is one error on the field naming the fix (issue 31 section 2, not one
per entry above 1); a sieve table whose finest sieve passes some material (first cumulative
fraction above 0) is accepted, that finer part is left out and the rest rescaled to 0..1, as
the field's description, the engine, the admission's moments and a result warning all say."""

from __future__ import annotations

import numpy as np
import pytest

from api_schemas import SimulationRequest
from api_schemas.scene import TablePsd
from engine import psd as engine_psd
from runout.summary import psd_warnings

RADII_13 = [1e-3 * (1 + i) for i in range(13)]
PERCENT_13 = [0, 1, 3, 8, 15, 25, 38, 50, 62, 75, 88, 97, 100]
FIELD = ("scene", "particles", "psd", "cumulative_fraction")


def _table(body, radii, fractions, basis="number"):
    body["scene"]["particles"]["psd"] = {"kind": "table", "radius_m": radii, "cumulative_fraction": fractions,
                                         "basis": basis}
    return body


@pytest.mark.parametrize("radii, fractions", [
    ([0.004, 0.005, 0.006, 0.007], [0, 3, 50, 100]),
    (RADII_13, PERCENT_13),
    ([0.005, 0.01], [0, 100]),
    ([0.005, 0.01, 0.015], [3, 50, 99.5]),  # percent that does not end at 100: still percent
])
def test_a_table_in_percent_is_one_error_on_the_field_naming_the_fix(body, error_locs, radii, fractions):
    errors = error_locs(SimulationRequest, _table(body, radii, fractions))
    assert list(errors) == [FIELD]
    error = errors[FIELD]
    assert error["type"] == "psd_table_percent"
    assert "fractions 0..1" in error["msg"] and "percent" in error["msg"] and "divide every entry by 100" in error["msg"]


@pytest.mark.parametrize("fractions, loc", [
    ([0.0, 1.2], FIELD + (1,)),  # one entry a little above 1: a typo, named where it is
    ([0.0, 50, 250], FIELD + (2,)),  # above 100: not percent either
    ([2.0, 2.0, 2.0], FIELD + (0,)),  # constant: not a percent table
])
def test_values_that_are_not_percent_keep_their_per_entry_errors(body, error_locs, fractions, loc):
    radii = [0.005, 0.01, 0.015][:len(fractions)]
    errors = error_locs(SimulationRequest, _table(body, radii, fractions))
    assert loc in errors and FIELD not in errors


def test_a_sieve_table_is_accepted_and_dumps_as_given(body):
    request = SimulationRequest.model_validate(_table(body, [0.004, 0.005, 0.006, 0.007], [0.03, 0.2, 0.5, 1.0]))
    psd = request.scene.particles.psd
    assert psd.cumulative_fraction == [0.03, 0.2, 0.5, 1.0] and psd.below_finest_fraction == 0.03
    assert request.model_dump(mode="json")["scene"]["particles"]["psd"] == body["scene"]["particles"]["psd"]


@pytest.mark.parametrize("basis", ["number", "mass"])
def test_the_part_below_the_finest_sieve_is_left_out_and_the_rest_rescaled(basis):
    radii, given = [0.004, 0.005, 0.006, 0.007], np.array([0.03, 0.2, 0.5, 1.0])
    rescaled = (given - 0.03) / 0.97
    rescaled[0], rescaled[-1] = 0.0, 1.0
    engine = engine_psd.TablePSD(np.array(radii), given, basis)
    assert engine.below_finest_fraction == 0.03
    assert np.array_equal(engine.cumulative_fraction, rescaled)
    same = engine_psd.TablePSD(np.array(radii), rescaled, basis)
    assert engine_psd.psd_statistics(engine) == engine_psd.psd_statistics(same)
    model = TablePsd(radius_m=radii, cumulative_fraction=list(given), basis=basis)
    for k in (1, 3):  # the admission's moments are those of what the engine samples
        expected = TablePsd(radius_m=radii, cumulative_fraction=list(rescaled), basis=basis).number_moment(k)
        assert model.number_moment(k) == pytest.approx(expected, rel=1e-12)
    rng = np.random.default_rng(1)
    assert engine_psd.sample_radii(engine, 2000, rng).min() >= radii[0]  # no grain below the finest sieve


def test_a_table_starting_at_zero_keeps_its_bits():
    radii, given = np.array([0.004, 0.005, 0.007]), np.array([0.0, 0.3, 1.0])
    engine = engine_psd.TablePSD(radii, given, "mass")
    assert engine.below_finest_fraction == 0.0
    assert engine.cumulative_fraction.tobytes() == given.tobytes()


def test_the_description_says_how_the_part_below_the_finest_sieve_is_treated():
    text = TablePsd.model_json_schema()["properties"]["cumulative_fraction"]["description"]
    assert "finest sieve" in text and "left out" in text and "rescaled" in text and "percent" in text


def test_a_sieve_table_gets_a_result_warning_and_a_plain_one_none(body):
    sieve = SimulationRequest.model_validate(_table(body, [0.004, 0.005, 0.006, 0.007], [0.03, 0.2, 0.5, 1.0],
                                                    basis="mass"))
    [warning] = psd_warnings(sieve)
    assert "3% (by mass) passes the finest sieve" in warning and "left out" in warning
    plain = SimulationRequest.model_validate(_table(body, [0.004, 0.005, 0.006, 0.007], [0.0, 0.2, 0.5, 1.0]))
    assert psd_warnings(plain) == []


def test_the_percent_error_keeps_the_other_fields_errors(body, error_locs):
    errors = error_locs(SimulationRequest, _table(body, [0.005, -1.0, 0.015], [0, 50, 100]))
    assert FIELD in errors and ("scene", "particles", "psd", "radius_m", 1) in errors
    assert not any(loc[:4] == FIELD and len(loc) == 5 for loc in errors)  # no per-entry "<= 1" left
