"""peaks.csv and runout.csv read back with the csv module equal result.json and result.h5."""

import csv
import json

import h5py
import numpy as np

import runout.writers as writers
from runout.writers.csv_tables import PEAK_COLUMNS, RUNOUT_COLUMNS


def _rows(path):
    with open(path, newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def test_peaks_csv_is_the_result_json_peak_table(make_record, tmp_path):
    writers.write_all(make_record(), tmp_path)
    peaks = json.loads((tmp_path / "result.json").read_text())["peaks"]
    rows = _rows(tmp_path / "peaks.csv")
    assert tuple(rows[0]) == PEAK_COLUMNS == ("component", "value_m_s", "time_s", "y_m", "z_m")
    assert [row["component"] for row in rows] == list(peaks)
    for row in rows:
        for key in PEAK_COLUMNS[1:]:
            assert float(row[key]) == peaks[row["component"]][key], key  # exact round trip


def test_runout_csv_is_l_front_and_furthest_of_t(make_record, tmp_path):
    record = make_record(fields=False, trajectories=False)
    writers.write_all(record, tmp_path)
    summary = json.loads((tmp_path / "result.json").read_text())
    rows = _rows(tmp_path / "runout.csv")
    assert tuple(rows[0]) == RUNOUT_COLUMNS == ("time_s", "runout_m", "front_m", "furthest_m")
    column = {key: [float(row[key]) for row in rows] for key in RUNOUT_COLUMNS}
    assert column["time_s"] == summary["runout"]["time_s"]
    assert column["runout_m"] == summary["runout"]["length_m"]
    with h5py.File(tmp_path / "result.h5", "r") as root:
        for key in ("runout_m", "front_m", "furthest_m"):
            np.testing.assert_array_equal(column[key], root[f"observables/{key}/value"][()])


def test_no_peaks_requested_no_peaks_csv(make_record, tmp_path):
    record = make_record(profiles=False, trajectories=False)
    del record.summary["peaks"]
    artifacts = writers.write_all(record, tmp_path)
    assert "peaks_csv" not in artifacts and not (tmp_path / "peaks.csv").exists()
    assert (tmp_path / "runout.csv").is_file()


def test_undefined_values_are_empty_cells(make_record, tmp_path):
    record = make_record(profiles=False, trajectories=False)
    record.summary["peaks"]["vz"] = {"value_m_s": float("nan"), "time_s": None,
                                     "y_m": None, "z_m": None}
    writers.write_all(record, tmp_path)
    vz = _rows(tmp_path / "peaks.csv")[1]
    assert vz == {"component": "vz", "value_m_s": "", "time_s": "", "y_m": "", "z_m": ""}
