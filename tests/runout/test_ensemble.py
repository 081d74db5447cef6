"""An ensemble's runs side by side (issue 9): the same result as one after another."""

import json

import h5py
import numpy as np
import pytest

from api_schemas import SimulationRequest
from runout import ensemble
from runout.interfaces.cli import main
from runout.pipeline import FRAMES_FILE, run_request

from .scenes import tiny, without_timings



def ensemble_request(outputs=("runout", "profiles", "fields", "peaks", "particles")):
    body = tiny(outputs=list(outputs))
    body["run"].update(seeds=[2, 3], companion_run=True)
    return SimulationRequest.model_validate(body)


def datasets(path):
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
        for name in [n for n, v in out.items() if v.dtype.names]:  # compound (the peak table): by field
            table = out.pop(name)
            out.update({f"{name}.{field}": table[field] if table[field].dtype.kind == "f"
                        else np.frombuffer(table[field].tobytes(), np.uint8) for field in table.dtype.names})
        out["attrs"] = json.loads(f.attrs["summary"])
    return out


@pytest.fixture(scope="module")
def sequential(tmp_path_factory):
    out = tmp_path_factory.mktemp("sequential")
    return run_request(ensemble_request(), out), out


def test_parallel_runs_gather_into_the_sequential_result(sequential, tmp_path):
    summary, seq_dir = sequential
    parallel = ensemble.run_parallel(ensemble_request(), tmp_path, jobs=2)
    assert without_timings(parallel) == without_timings(summary)
    assert parallel["accuracy"]["estimates"]["seed_spread"]["seeds"] == 3
    assert parallel["cost"]["parallel_runs"] == 2 and summary["cost"]["parallel_runs"] == 1
    a, b = datasets(seq_dir / "result.h5"), datasets(tmp_path / "result.h5")
    assert a.keys() == b.keys()
    for name in a:
        if name != "attrs":
            numeric = np.asarray(a[name]).dtype.kind in "fc"
            assert np.array_equal(a[name], b[name], equal_nan=numeric), name
    assert not (tmp_path / FRAMES_FILE).exists()


def test_a_failed_run_fails_the_whole_request_and_leaves_no_files(tmp_path, monkeypatch):
    real = ensemble.simulate

    def fail_for_seed_3(request, the_plan, seed, **kwargs):  # inherited by the forked children
        if seed == 3:
            raise RuntimeError("seed 3 broke")
        return real(request, the_plan, seed, **kwargs)

    monkeypatch.setattr(ensemble, "simulate", fail_for_seed_3)
    with pytest.raises(RuntimeError, match="seed 3 broke"):
        ensemble.run_parallel(ensemble_request(), tmp_path, jobs=2)
    assert list(tmp_path.iterdir()) == []


def test_the_cli_runs_seeds_in_parallel_by_default_and_serially_with_jobs_1(tmp_path, sequential, capsys):
    summary, _ = sequential
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(ensemble_request().as_json()))
    for jobs in ("2", "1"):
        out = tmp_path / jobs
        assert main(["run", str(scene), "--out", str(out), "--quiet", "--jobs", jobs]) == 0
        written = json.loads((out / "result.json").read_text())
        assert without_timings(written) == without_timings(summary)
    with pytest.raises(SystemExit):
        main(["run", str(scene), "--out", str(tmp_path / "x"), "--jobs", "0"])
    assert "must be at least 1" in capsys.readouterr().err
