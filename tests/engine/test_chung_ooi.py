"""engine/verification/chung_ooi.py: the Chung & Ooi (2011) particle-level suite passes on
this engine, its records have the documented shape, and the verdicts follow the tolerances."""

import json
import math

import pytest

from engine.verification import chung_ooi
from engine.verification.analytic import oblique_sticking_limit_angle_deg


@pytest.fixture(scope="module")
def records():
    return chung_ooi.run_all()


def test_every_test_with_a_tolerance_passes(records):
    checked = [r for r in records if r["tolerance"] is not None]
    assert len(checked) >= 15
    failed = [(r["name"], r["relative_error"]) for r in checked if not r["passed"]]
    assert not failed, failed
    assert all(r["relative_error"] <= r["tolerance"] == chung_ooi.TOLERANCE for r in checked)
    assert chung_ooi.all_passed(records)


def test_records_have_the_documented_keys(records):
    for r in records:
        assert tuple(r) == chung_ooi.RECORD_KEYS, r["name"]
        assert isinstance(r["name"], str) and r["name"]
        assert set(r["measured"]) == set(r["analytic"]) and r["measured"], r["name"]
        assert all(math.isfinite(v) for v in (*r["measured"].values(), *r["analytic"].values())), r["name"]
        for key in ("E_pa", "nu", "radius_m", "density_kg_m3", "speed_m_s"):
            assert key in r["inputs"], (r["name"], key)
    assert len({r["name"] for r in records}) == len(records)
    json.dumps({"tests": records}, allow_nan=False)  # strict JSON: no NaN or inf anywhere


def test_every_part_of_the_suite_is_there(records):
    first = {r["name"].split()[0] for r in records}
    assert first == {"1", "2", "3", "4", "7", "L"}
    restitutions = [r["inputs"]["restitution"] for r in records if r["name"].startswith("3 ")]
    assert min(restitutions) == 0.1 and max(restitutions) == 1.0 and len(restitutions) >= 5
    for r in records:
        if r["name"].startswith(("1 ", "2 ", "7 ")):
            assert set(r["measured"]) == {"contact_duration_s", "max_overlap_m", "max_force_n"}
        if r["name"].startswith("L "):
            assert set(r["measured"]) == {"contact_duration_s", "restitution"}


def test_oblique_impacts_are_checked_only_above_the_sliding_limit(records):
    oblique = [r for r in records if r["name"].startswith("4 ")]
    limit = oblique_sticking_limit_angle_deg(0.98, 0.092)
    above = [r for r in oblique if r["inputs"]["angle_deg"] > limit]
    below = [r for r in oblique if r["inputs"]["angle_deg"] <= limit]
    assert above and below
    for r in oblique:
        assert {"friction", "angle_deg", "restitution"} <= set(r["inputs"])
        assert set(r["measured"]) == {"tangential_restitution", "angular_velocity_after_rad_s", "rebound_angle_deg"}
    for r in above:
        assert r["tolerance"] == chung_ooi.TOLERANCE and r["passed"] is True and r["note"] is None
    for r in below:
        assert r["tolerance"] is None and r["passed"] is None and chung_ooi.verdict(r) == "INFO"
        assert "Mindlin" in r["note"]
        assert r["analytic"]["tangential_restitution"] == pytest.approx(5.0 / 7.0)  # the rolling limit


def test_verdicts_and_the_table(records):
    failing = dict(records[0], relative_error=0.5, passed=False)
    assert chung_ooi.verdict(failing) == "FAIL" and not chung_ooi.all_passed([*records, failing])
    lines = chung_ooi.table_lines(records)
    assert len(lines) == len(records) + 1
    assert len({len(line) for line in lines}) == 1  # fixed width
    assert [line.split()[-1] for line in lines[1:]] == [chung_ooi.verdict(r) for r in records]
