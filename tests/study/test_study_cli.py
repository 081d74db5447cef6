"""One real, tiny study through the CLI: the files and the study.json contract."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from api_schemas import StudyResult
from tests.cli_support import run_on_spec

CONTRACT = ("dt_s", "dt_fraction_of_tc", "wall_time_s", "particle_steps", "runout_m",
            "runout_error_m", "runout_seed_spread_m")
TINY = {
    "scene": {"channel": {"length_m": 0.3, "width_m": 0.05, "height_m": 0.1, "reservoir_length_m": 0.05},
              "material": {"density_kg_m3": 2000.0},
              "particles": {"psd": {"kind": "monodisperse", "radius_m": 0.004}, "count": 30},
              "contact": {"normal": {"stiffness_n_m": 2.0e4, "damping_n_s_m": 0.5},
                          "tangential": {"stiffness_n_m": 2.0e3, "damping_n_s_m": 0.1, "friction": 0.5}},
              "gravity_m_s2": 9.81},
    "run": {"end_time_s": 0.2, "output_interval_s": 0.02, "seed": 1,
            "settling": {"min_time_s": 0.05, "max_time_s": 0.2}},
    "levels_dt_fraction_of_tc": [0.1, 0.05, 0.025],
    "seeds": [1, 2],
}


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory):
    return run_on_spec(tmp_path_factory.mktemp("study"), "study", TINY, "--quiet")


def test_study_json_contract(study_dir):
    data = json.loads((study_dir / "study.json").read_text())
    result = StudyResult.model_validate(data)
    levels = data["levels"]
    assert [row["dt_fraction_of_tc"] for row in levels] == [0.1, 0.05, 0.025]
    for row in levels:
        assert set(CONTRACT) <= set(row)
        assert row["particle_steps"] == pytest.approx(30 * row["steps"], rel=1e-6)
        assert len(row["runout_by_seed_m"]) == 2 and row["runout_seed_spread_m"] is not None
        assert row["runout_m"] == pytest.approx(np.mean(row["runout_by_seed_m"]))
    # dt halves -> t_c is common: dt_s / fraction is one number
    t_c = [row["dt_s"] / row["dt_fraction_of_tc"] for row in levels]
    assert t_c == pytest.approx([t_c[0]] * 3)
    assert levels[-1]["runout_error_m"] is None
    assert levels[0]["runout_error_m"] == pytest.approx(abs(levels[0]["runout_m"] - levels[-1]["runout_m"]))
    assert result.dominant_error in ("time_step", "seed")
    assert data["work_precision_plot"] == "work_precision.png"


def test_plot_and_h5_written(study_dir):
    png = (study_dir / "work_precision.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    data = json.loads((study_dir / "study.json").read_text())
    with h5py.File(study_dir / "study.h5") as root:
        levels = root["levels"]
        assert levels["dt_s"].attrs["units"] == "s" and levels["runout_error_m"].attrs["units"] == "m"
        assert levels["peak_vz_m_s"].attrs["units"] == "m/s"
        np.testing.assert_allclose(levels["runout_m"][()], [r["runout_m"] for r in data["levels"]])
        assert np.isnan(levels["runout_error_m"][-1])
        assert levels["runout_by_seed_m"].shape == (3, 2)
        assert json.loads(root.attrs["study"]) == data
    assert not list(study_dir.glob(".*tmp*"))  # atomic writes leave no temporaries
