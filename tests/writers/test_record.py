"""RunRecord.validate: shapes that disagree are refused with the array's name."""

import dataclasses

import numpy as np
import pytest


def test_synthetic_record_is_valid(make_record):
    record = make_record()
    assert record.validate() is record


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda r: setattr(r, "runout_m", r.runout_m[:-1]), "runout_m"),
        (lambda r: setattr(r, "times_s", r.times_s.reshape(1, -1)), "times_s must be 1-D"),
        (lambda r: r.energies.update(kinetic_j=np.zeros(3)), "energies.kinetic_j"),
        (lambda r: r.energies.update(thermal_j=r.times_s), "unknown energy"),
        (lambda r: setattr(r.profiles, "height_m", r.profiles.height_m[:, :-1]),
         "profiles.height_m"),
        (lambda r: setattr(r.fields, "vz_m_s", r.fields.vz_m_s.transpose(0, 2, 1)),
         "fields.vz_m_s"),
        (lambda r: setattr(r.trajectories, "mass_kg", r.trajectories.mass_kg[:-1]),
         "trajectories.mass_kg"),
        (lambda r: setattr(r.trajectories, "velocity_m_s", r.trajectories.velocity_m_s[..., :2]),
         "trajectories.velocity_m_s"),
        (lambda r: setattr(r.trajectories, "time_s", r.trajectories.time_s[:1]),
         "trajectories.time_s"),
    ],
)
def test_validate_names_the_bad_array(make_record, mutate, message):
    record = make_record()
    mutate(record)
    with pytest.raises(ValueError, match=message):
        record.validate()


def test_optional_parts_default_to_none(make_record):
    record = make_record(profiles=False, fields=False, trajectories=False)
    assert (record.profiles, record.fields, record.trajectories) == (None, None, None)
    fields = {f.name: f.default for f in dataclasses.fields(record)}
    assert fields["profiles"] is fields["fields"] is fields["trajectories"] is None


def test_channel_comes_from_the_request_scene(make_record):
    record = make_record(profiles=False, fields=False, trajectories=False)
    assert record.channel["reservoir_length_m"] == 0.15
    record.request = {"scene": {}}
    assert record.channel is None
    record.request = {}
    assert record.channel is None
