"""Plots a designer reads: a true time scale on the profiles, the seed paper beside ours."""

import numpy as np
import pytest
from matplotlib.colors import BoundaryNorm, Normalize
from matplotlib.text import Text

from api_schemas import get_preset
from api_schemas.seed_reference import SEED_CASES
from runout.writers.plots import (
    _TIME_CMAP, _profile_indices, profiles_figure, runout_figure, time_norm, velocity_figure,
    write_plots,
)

SEED_LINE = "seed paper: H = 0.165 m, L = 0.387 m (see docs/validation.md: packing differs)"


def _texts(fig) -> str:
    return "\n".join(t.get_text() for t in fig.findobj(Text))


def _uneven(record):
    """Keep the record's times unevenly spaced, as a real run's profile selection is."""
    keep = np.unique(np.concatenate([np.arange(0, 8), np.arange(8, 20, 4), [len(record.times_s) - 1]]))
    record.times_s = record.times_s[keep]
    for name in ("runout_m", "front_m", "furthest_m"):
        setattr(record, name, getattr(record, name)[keep])
    record.energies = {k: v[keep] for k, v in record.energies.items()}
    record.profiles.height_m = record.profiles.height_m[keep]
    return record


def test_profile_colours_are_linear_in_time(make_record):
    record = _uneven(make_record(fields=False, trajectories=False))
    fig, colorbar = profiles_figure(record)
    times = record.times_s[_profile_indices(record.times_s, record.profiles.height_m)]
    assert np.ptp(np.diff(times)) > 0.1  # the drawn times are unevenly spaced

    norm = colorbar.mappable.norm
    assert type(norm) is Normalize and not isinstance(norm, BoundaryNorm)
    assert (norm.vmin, norm.vmax) == (times[0], times[-1])
    # linear in time: equal steps in t are equal steps along the colour bar
    probe = np.linspace(times[0], times[-1], 7)
    assert np.allclose(np.diff(norm(probe)), 1.0 / 6.0)

    lines = [line for line in fig.axes[0].get_lines() if line.get_gid() == "profile"]
    assert len(lines) == len(times)
    for line, t in zip(lines, times):
        assert np.allclose(line.get_color(), colorbar.cmap(norm(t)))
        assert np.allclose(line.get_color(), _TIME_CMAP(norm(t)))


def test_profile_colour_bar_ticks_are_round_times(make_record):
    record = _uneven(make_record(fields=False, trajectories=False))
    _, colorbar = profiles_figure(record)
    ticks = np.asarray(colorbar.get_ticks())
    lo, hi = colorbar.mappable.norm.vmin, colorbar.mappable.norm.vmax
    ticks = ticks[(ticks >= lo - 1e-9) & (ticks <= hi + 1e-9)]
    assert len(ticks) >= 3
    steps = np.diff(ticks)
    assert np.allclose(steps, steps[0])  # evenly spaced ticks on a linear scale ...
    assert np.allclose(ticks / steps[0], np.round(ticks / steps[0]))  # ... at round times
    assert steps[0] in (0.1, 0.2, 0.25, 0.5, 1.0, 2.0)


def test_time_norm_of_a_single_time_is_finite():
    norm = time_norm(np.array([0.3]))
    assert norm.vmin < 0.3 < norm.vmax and np.isfinite(norm(0.3))


@pytest.fixture
def seed_record(make_record):
    """The synthetic record as if it ran paper-mono-a1.1 (its request = the preset's)."""
    record = make_record(trajectories=False)
    record.request = get_preset("paper-mono-a1.1").as_json()
    record.summary["column"]["height_m"] = 0.1866
    return record


def test_seed_preset_plots_show_the_paper_beside_ours(seed_record):
    text = _texts(runout_figure(seed_record))
    assert SEED_LINE in text
    assert "seed paper: L = 0.387 m at t = 1 s" in text
    profiles = _texts(profiles_figure(seed_record)[0])
    assert SEED_LINE in profiles and "ours: H = 0.187 m" in profiles
    for component in ("vy", "vz"):
        fig = velocity_figure(seed_record.fields, seed_record.summary["peaks"][component],
                              component, seed=SEED_CASES["paper-mono-a1.1"])
        assert "Table 2" in _texts(fig)


def test_seed_preset_plots_render(seed_record, tmp_path):
    written = write_plots(seed_record, tmp_path)
    assert len(written) == 4 and all((tmp_path / p).stat().st_size > 10_000 for p in written)


def test_other_scenes_show_no_seed_values(make_record):
    record = make_record(trajectories=False)  # its request is a channel only, no preset
    assert "seed paper" not in _texts(runout_figure(record))
    assert "seed paper" not in _texts(profiles_figure(record)[0])


def test_a_changed_preset_scene_is_not_the_seed_case(seed_record):
    body = get_preset("paper-mono-a1.1").as_json()
    body["scene"]["particles"]["count"] = 499
    seed_record.request = body
    assert "seed paper" not in _texts(runout_figure(seed_record))
