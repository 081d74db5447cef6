"""work_precision.png from synthetic study trees: one seed, no peaks, labels."""

from __future__ import annotations

import pytest

from runout.study import assemble_study
from runout.writers.study_plot import level_label, write_work_precision_plot

from .conftest import fake_summary

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("fraction, label", [(0.1, "$t_c/10$"), (0.05, "$t_c/20$"),
                                             (0.01, "$t_c/100$"), (0.03, "$0.03\\,t_c$")])
def test_level_label(fraction, label):
    assert level_label(fraction) == label


@pytest.mark.parametrize("with_peaks", [True, False])
def test_plot_without_seed_spread_or_peaks(tmp_path, make_study, with_peaks):
    levels = [0.1, 0.05, 0.02]
    runs = [(f, 1, fake_summary(f, 0.4 + f, (1.0 + f) if with_peaks else None, wall_s=1.0 / f))
            for f in levels]
    result = assemble_study(make_study(levels), runs)
    path = write_work_precision_plot(tmp_path / "wp.png", result)
    assert path.read_bytes()[:8] == PNG
    assert [p.name for p in tmp_path.iterdir()] == ["wp.png"]
