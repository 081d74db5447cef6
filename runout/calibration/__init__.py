"""Calibration (issue 12 §2-3): lab measurements in, parameters with credible intervals out.

Pure (no engine, no files): `design.propose(spec, runs) -> Batch | Done` is the resumable
state machine a driver loops on; `inference` holds the surrogate, likelihood and posterior;
`observables.extract` reads a run's result.json tree; `prediction` plans and assembles a
prediction at posterior draws. `local` is the CLI's driver (DEM runs in a process pool)
and `plots` draws posterior.png and observables.png.
"""

from .design import Batch, CalibrationFailed, Done, evaluated, propose, run_calibration

__all__ = ["Batch", "CalibrationFailed", "Done", "evaluated", "propose", "run_calibration"]
