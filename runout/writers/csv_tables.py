"""CSV exports for spreadsheets: the peak table and the run-out time series.

    peaks.csv    component,value_m_s,time_s,y_m,z_m   one row per velocity component (the
                 seed paper's Table 2 shape); written only when the request asked for peaks
    runout.csv   time_s,runout_m,front_m,furthest_m   one row per output time: L(t),
                 front(t) and furthest(t)

Plain RFC 4180 CSV (comma, header row, CRLF line ends as the csv module writes them),
UTF-8 without BOM. Times count from the release; an undefined value is an empty cell.
Numbers are written with `repr`, so a reader gets back exactly the floats of result.json
and result.h5. Both files are written atomically (runout.writers.atomic).
"""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path

import numpy as np

from runout.record import RunRecord
from runout.writers.atomic import atomic_write_bytes
from runout.writers.h5md import PEAK_FIELDS, peak_rows

PEAKS_CSV = "peaks.csv"
RUNOUT_CSV = "runout.csv"
PEAK_COLUMNS = ("component", *(key for key, _ in PEAK_FIELDS))
RUNOUT_COLUMNS = ("time_s", "runout_m", "front_m", "furthest_m")


def _cell(value) -> str:
    if isinstance(value, str):
        return value
    number = float(value)
    return "" if math.isnan(number) else repr(number)


def _csv_bytes(columns: tuple[str, ...], rows) -> bytes:
    buffer = io.StringIO(newline="")
    writer = csv.writer(buffer)
    writer.writerow(columns)
    writer.writerows([_cell(v) for v in row] for row in rows)
    return buffer.getvalue().encode("utf-8")


def peaks_csv(table: dict) -> bytes:
    """The peak table as CSV."""
    return _csv_bytes(PEAK_COLUMNS, peak_rows(table))


def runout_csv(record: RunRecord) -> bytes:
    """L(t), front(t) and furthest(t) at the output times as CSV."""
    columns = [np.asarray(getattr(record, name), dtype=np.float64)
               for name in ("times_s", "runout_m", "front_m", "furthest_m")]
    return _csv_bytes(RUNOUT_COLUMNS, zip(*columns, strict=True))


def write_csv_tables(record: RunRecord, out_dir: str | os.PathLike) -> list[str]:
    """Write runout.csv, and peaks.csv when the summary has peaks; return relative paths."""
    out = Path(out_dir)
    written = [RUNOUT_CSV]
    atomic_write_bytes(out / RUNOUT_CSV, runout_csv(record))
    table = record.summary.get("peaks") if isinstance(record.summary, dict) else None
    if isinstance(table, dict) and table:
        atomic_write_bytes(out / PEAKS_CSV, peaks_csv(table))
        written.insert(0, PEAKS_CSV)
    return written
