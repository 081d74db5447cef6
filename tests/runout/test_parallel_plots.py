"""Plots drawn in two processes (runout.writers.plots.write_plots with processes=2, what
`runout run` asks for where a second core is free) are the serial write's files, byte for
byte: from a real run, whose velocity maps read the fields from the still-open frames
file in the forked child while the parent reads them for ParaView's field files (the same
bytes too); tests/writers/test_plots.py: a child that fails leaves its plots to the
parent."""

import h5py
import numpy as np

from api_schemas import SimulationRequest
from runout.pipeline import run_request
from runout.writers import plots
from tests.runout.scenes import tiny, without_timings

PLOTS = ["profiles.png", "runout.png", "velocity_vy.png", "velocity_vz.png"]


def test_two_processes_write_the_serial_files(tmp_path, monkeypatch):
    forks = []
    real = plots._draw_in_child
    monkeypatch.setattr(plots, "_draw_in_child",
                        lambda tasks: forks.append([t.path.name for t in tasks]) or real(tasks))
    request = SimulationRequest.model_validate(tiny())
    serial = run_request(request, tmp_path / "serial")
    assert forks == []
    parallel = run_request(request, tmp_path / "parallel", plot_processes=2)
    assert forks == [["velocity_vy.png", "velocity_vz.png"]]  # the maps, which read the frames file
    assert without_timings(parallel) == without_timings(serial)
    for name in PLOTS:
        assert (tmp_path / "parallel/plots" / name).read_bytes() == (tmp_path / "serial/plots" / name).read_bytes()
    assert sorted(p.name for p in (tmp_path / "parallel" / "plots").iterdir()) == PLOTS  # no temporary files
    paraview = sorted(p.relative_to(tmp_path / "serial") for p in (tmp_path / "serial" / "paraview").rglob("*.vti"))
    assert len(paraview) > 3  # a field frame each output
    for relative in paraview:
        assert (tmp_path / "parallel" / relative).read_bytes() == (tmp_path / "serial" / relative).read_bytes()
    with h5py.File(tmp_path / "serial" / "result.h5") as a, h5py.File(tmp_path / "parallel" / "result.h5") as b:
        fields = list(a["fields"])
        assert "vy_m_s" in fields
        for k in fields:  # empty cells are NaN
            np.testing.assert_array_equal(a["fields"][k][()], b["fields"][k][()])

