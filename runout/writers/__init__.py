"""Result files of a run: result.h5, plots, the ParaView sidecar, CSV tables, result.json.

Every file is written atomically (`runout.writers.atomic`), and result.json is written
last, so its presence means every other artifact of the run is complete.

The writers are imported on first use (`from runout.writers import write_vtk` works as
before): a module that needs one helper of this package (the atomic writes, the frames
file) does not import the ParaView, CSV and JSON writers with it, and a command-line run
imports them beside its step loop instead of before it
(docs/benchmarks.md, "Why the product path is as it is: imports beside the step loop").
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import lazy_loader

if TYPE_CHECKING:
    from runout.record import RunRecord

__getattr__, _lazy_dir, _ = lazy_loader.attach(__name__, submod_attrs={
    "h5md": ["read_result_h5", "write_result_h5"], "result_json": ["write_result_json"],
    "vtk": ["write_paraview", "write_vtk"], "csv_tables": ["write_csv_tables"]})

RESULT_JSON = "result.json"
RESULT_H5 = "result.h5"

__all__ = ["read_result_h5", "write_all", "write_paraview", "write_plots", "write_result_h5",
           "write_result_json", "write_vtk"]


def write_plots(record: RunRecord, out_dir: str | os.PathLike, processes: int = 1,
                meanwhile: Callable[[], object] | None = None,
                after_frames: Callable[[], object] | None = None) -> list[str]:
    """`runout.writers.plots.write_plots`, imported on first use: matplotlib takes about
    0.5 s to import, and a process that writes no plots (a warm-up, an ensemble's extra
    runs, a service that never plots) need not pay it."""
    from runout.writers.plots import write_plots as write

    return write(record, out_dir, processes, meanwhile, after_frames)


def write_all(record: RunRecord, out_dir: str | os.PathLike, *, plot_processes: int = 1) -> dict[str, str]:
    """Write every artifact the record allows; return {artifact: path relative to out_dir}.

    Keys: "result_h5", "plot_<name>" per plot (`plots/<name>.png`), "paraview_pvd" when
    trajectories exist, "paraview_fields_pvd" when fields exist, "paraview_channel" with
    either (`runout.writers.vtk.write_paraview`), "runout_csv" and "peaks_csv" (when peaks
    were asked for), and "result_json" (written last). plot_processes: see write_plots.
    """
    write_csv_tables, write_result_h5, write_result_json, write_paraview = (
        _writer(name) for name in ("write_csv_tables", "write_result_h5", "write_result_json",
                                   "write_paraview"))
    out = Path(out_dir)
    record.validate()
    # a result.json left by an earlier attempt must not vouch for this one's files
    (out / RESULT_JSON).unlink(missing_ok=True)
    artifacts = {}
    paraview = {}

    def result_h5() -> None:  # completes and closes the frames file
        artifacts["result_h5"] = write_result_h5(out / RESULT_H5, record).relative_to(out).as_posix()

    # plots and ParaView first: they read streamed frames from the still-open file, which
    # result.h5's writer then completes and moves into place. ParaView's files, and
    # result.h5 once no plot still to draw reads the frames, are written while a plot
    # child draws (write_plots' meanwhile and after_frames).
    plotted = write_plots(record, out, plot_processes,
                          meanwhile=lambda: paraview.update(write_paraview(record, out)),
                          after_frames=result_h5)
    artifacts = {**{f"plot_{Path(relative).stem}": relative for relative in plotted}, **paraview,
                 **artifacts}
    for relative in write_csv_tables(record, out):
        artifacts[f"{Path(relative).stem}_csv"] = relative
    write_result_json(out / RESULT_JSON, record.summary)
    artifacts["result_json"] = RESULT_JSON
    return artifacts


def _writer(name: str):
    """This package's `name`: what a caller set there (a test's spy), else imported."""
    return globals()[name] if name in globals() else __getattr__(name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_lazy_dir()))
