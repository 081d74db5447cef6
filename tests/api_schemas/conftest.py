"""Shared inputs: the issue-4 example body, verbatim, and a helper to read error locs."""

from __future__ import annotations

import copy
import json

import pytest
from pydantic import ValidationError

ISSUE_4_EXAMPLE = json.loads("""
{
  "scene": {
    "channel": {"length_m": 2.15, "width_m": 0.15, "height_m": 0.35, "reservoir_length_m": 0.15},
    "material": {"density_kg_m3": 2000},
    "particles": {"psd": {"kind": "monodisperse", "radius_m": 0.01}, "count": 500},
    "contact": {
      "normal":     {"stiffness_n_m": 2.0e4, "damping_n_s_m": 0.5},
      "tangential": {"stiffness_n_m": 2.0e3, "damping_n_s_m": 0.1, "friction": 0.5},
      "rolling":    {"stiffness_n_m": 2.0e3, "damping_n_s_m": 0.1, "friction": 0.05},
      "torsion":    {"stiffness_n_m": 2.0e3, "damping_n_s_m": 0.1, "friction": 0.05}
    },
    "gravity_m_s2": 9.81
  },
  "run": {"end_time_s": 2.5, "dt_fraction_of_tc": 0.02, "output_interval_s": 0.05, "seed": 1},
  "outputs": ["runout", "profiles", "fields", "peaks"]
}
""")


@pytest.fixture
def body() -> dict:
    """A fresh, mutable copy of the issue-4 example."""
    return copy.deepcopy(ISSUE_4_EXAMPLE)


def _error_locs(model, data) -> dict[tuple, dict]:
    with pytest.raises(ValidationError) as info:
        model.model_validate(data)
    return {tuple(e["loc"]): e for e in info.value.errors()}


@pytest.fixture
def error_locs():
    """`error_locs(model, data)`: validate expecting failure; map each error's loc to it."""
    return _error_locs
