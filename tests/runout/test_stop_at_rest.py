"""run.stop_at_rest end to end on the tiny scene: result.json's stop fields, files that end
at the stop, the full window without it, and the warning when end_time_s comes first."""

import h5py
import numpy as np
import pytest

from api_schemas import SimulationRequest
from api_schemas.result import RunResult
from runout.pipeline import run_request

from .scenes import tiny


def run(tmp_path, name, end_time_s, stop_at_rest=True, outputs=("runout", "profiles", "fields", "peaks")):
    body = tiny(outputs=list(outputs))
    body["run"].update(end_time_s=end_time_s, stop_at_rest=stop_at_rest)
    out = tmp_path / name
    return run_request(SimulationRequest.model_validate(body), out), out


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    base = tmp_path_factory.mktemp("stop")
    return run(base, "stopped", 1.5), run(base, "full", 1.5, stop_at_rest=False)


def test_a_run_at_rest_stops_and_its_files_end_at_the_stop(pair):
    (summary, out), _ = pair
    RunResult.model_validate(summary)
    r = summary["runout"]
    assert r["stop_reason"] == "at_rest" and r["stopped_at_s"] < 1.0
    assert r["time_s"][-1] == r["stopped_at_s"]
    assert r["rest_criterion"]["met"] and r["rest_criterion"]["first_met_at_s"] == r["stopped_at_s"]
    assert r["rest_criterion"]["stop_at_rest"] is True and r["rest_criterion"]["window_s"] == 0.2
    assert not any("still moving" in w for w in summary["warnings"])
    dt = summary["numerics"]["dt_s"]
    assert summary["numerics"]["collapse_steps"] == pytest.approx(r["stopped_at_s"] / dt, abs=1)
    with h5py.File(out / "result.h5", "r") as h5:
        np.testing.assert_allclose(h5["observables/runout_m/time"][()], r["time_s"])
        assert h5["fields/time_s"][-1] == pytest.approx(r["stopped_at_s"])
    for name in ("runout", "profiles", "velocity_vy", "velocity_vz"):
        assert (out / "plots" / f"{name}.png").exists()


def test_without_stop_at_rest_the_run_covers_end_time_and_says_when_it_was_at_rest(pair):
    (stopped, _), (full, _) = pair
    r = full["runout"]
    assert r["stop_reason"] == "end_time" and r["time_s"][-1] == pytest.approx(1.5, abs=1e-4)
    assert r["rest_criterion"]["stop_at_rest"] is False and r["rest_criterion"]["met"]
    assert r["rest_criterion"]["first_met_at_s"] == stopped["runout"]["stopped_at_s"]
    assert abs(r["final_m"] - stopped["runout"]["final_m"]) <= 1e-3  # the bound of docs/accuracy.md
    dt = full["numerics"]["dt_s"]
    assert full["numerics"]["collapse_steps"] == pytest.approx(1.5 / dt, abs=1)
    assert full["numerics"]["collapse_steps"] > 1.5 * stopped["numerics"]["collapse_steps"]  # stopped by 1 s
    assert not any("still moving" in w for w in full["warnings"])


def test_end_time_reached_while_the_deposit_moves_is_a_warning(tmp_path):
    summary, _ = run(tmp_path, "short", 0.1, outputs=("runout",))
    r = summary["runout"]
    assert r["stop_reason"] == "end_time" and not r["rest_criterion"]["met"]
    [warning] = [w for w in summary["warnings"] if "still moving" in w]
    assert "run.end_time_s = 0.1 s" in warning and "not the final deposit" in warning
    assert f"{r['final_m']:.4g} m" in warning
