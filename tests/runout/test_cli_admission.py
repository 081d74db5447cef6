"""`runout study`, `sweep`, `calibrate` and `predict` apply the service's admission check to
every run (and to all of them together) unless --ignore-limits; `runout submit --label KEY=VALUE` and
`--notify-url URL` set the request's labels and webhook, checked like a --set."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from runout.interfaces.cli import EXIT_BAD_INPUT, EXIT_OK, main

from .scenes import tiny

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "service"))
from service_support import LiveServer  # noqa: E402

SWEEP = {"scene": tiny(), "parameters": [{"path": "scene.particles.count", "values": [20, 40]}], "seeds": [1, 2]}
STUDY = {**tiny(), "levels_dt_fraction_of_tc": [0.05, 0.02]}


def refused(argv, capsys) -> str:
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == EXIT_BAD_INPUT
    return capsys.readouterr().err


@pytest.fixture
def ran(monkeypatch):
    """The local runners replaced by a recorder: what reaches them is what was admitted."""
    calls = []

    def sweep(request, out, jobs=1, progress=None):
        calls.append(("sweep", request))
        return {"points": [], "fits": []}

    def study(request, out, progress=None):
        calls.append(("study", request))
        return {"levels": []}

    monkeypatch.setattr("runout.sweep_runner.run_sweep_locally", sweep)
    monkeypatch.setattr("runout.study_runner.run_study_locally", study)
    return calls


def test_a_sweep_is_admitted_run_by_run_and_as_a_whole(tmp_path, monkeypatch, capsys, ran):
    spec = tmp_path / "sweep.json"
    spec.write_text(json.dumps(SWEEP))
    out = tmp_path / "out"
    # at most 1.9e6 particle-steps a 20-particle run, 3.8e6 a 40-particle one, 1.15e7 all four
    monkeypatch.setenv("RUNOUT_MAX_PARTICLE_STEPS", "3e6")  # the 20-particle runs fit, the 40-particle ones not
    err = refused(["sweep", str(spec), "--out", str(out), "--quiet"], capsys)
    assert err.startswith("runout: error: point 1 (scene.particles.count=40), seed 1: the request exceeds the limits")
    assert "--ignore-limits" in err and "particle" in err
    monkeypatch.setenv("RUNOUT_MAX_PARTICLE_STEPS", "5e6")  # each run fits, the four together do not
    err = refused(["sweep", str(spec), "--out", str(out), "--quiet"], capsys)
    assert "parameters: particle-steps of the whole sweep" in err and "allowed at most 5e+06" in err
    assert not out.exists() and ran == []
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--ignore-limits"]) == EXIT_OK
    assert [kind for kind, _ in ran] == ["sweep"] and out.is_dir()
    monkeypatch.delenv("RUNOUT_MAX_PARTICLE_STEPS")  # the default limits admit it
    assert main(["sweep", str(spec), "--out", str(tmp_path / "ok"), "--quiet"]) == EXIT_OK


def test_a_study_is_admitted_level_by_level(tmp_path, monkeypatch, capsys, ran):
    scene = tmp_path / "study.json"
    scene.write_text(json.dumps(STUDY))
    monkeypatch.setenv("RUNOUT_MAX_PARTICLE_STEPS", "5e6")  # the coarse level fits, the fine one not
    err = refused(["study", str(scene), "--out", str(tmp_path / "no"), "--quiet"], capsys)
    assert err.startswith("runout: error: level dt_fraction_of_tc=0.02, seed 1: the request exceeds the limits")
    assert ran == [] and not (tmp_path / "no").exists()
    assert main(["study", str(scene), "--out", str(tmp_path / "yes"), "--quiet", "--ignore-limits"]) == EXIT_OK
    assert [kind for kind, _ in ran] == ["study"]


K_N = "scene.contact.normal.stiffness_n_m"
CALIBRATION = {"scene": tiny(outputs=["runout"]), "parameters": [{"path": K_N, "min": 1e4, "max": 1e5}],
               "measurements": [{"observable": "runout_m", "value": 0.06, "sigma": 0.005}],
               "budget": {"max_runs": 10, "confirmation_runs": 2}}


def steps_of(request) -> int:
    from service import cost
    from service.settings import Settings

    return cost.estimate(request, Settings()).particle_steps


def test_a_calibration_is_admitted_by_its_first_round_its_prior_corners_and_its_budget(tmp_path, monkeypatch,
                                                                                      capsys):
    from api_schemas.calibration import CalibrationRequest
    from runout.interfaces.cli import calibration_runs

    calls = []
    monkeypatch.setattr("runout.calibration.local.calibrate_locally",
                        lambda spec, out, jobs, log=None: calls.append(spec) or {
                            "parameters": [], "correlation": [], "cost": {"runs": 0}, "rounds": 0,
                            "stop_reason": "budget", "warnings": []})
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps(CALIBRATION))
    runs = calibration_runs(CalibrationRequest.model_validate(CALIBRATION))
    first = max(steps_of(r) for name, r in runs if name.startswith("first-round"))
    corner = max(steps_of(r) for name, r in runs if name.startswith("the prior's corner"))
    assert first < corner  # the stiffest corner has the smallest time step
    argv = ["calibrate", str(spec), "--out", str(tmp_path / "out"), "--quiet"]
    monkeypatch.setenv("RUNOUT_MAX_PARTICLE_STEPS", str(first))  # the first round fits, the corner not
    err = refused(argv, capsys)
    assert err.startswith(f"runout: error: the prior's corner ({K_N}=1e+05), seed ") and "exceeds the limits" in err
    monkeypatch.setenv("RUNOUT_MAX_PARTICLE_STEPS", str(corner * 5))  # every run fits, ten at the dearest not
    assert "budget.max_runs: particle-steps of the whole calibration" in refused(argv, capsys)
    assert calls == [] and not (tmp_path / "out").exists()
    assert main([*argv, "--ignore-limits"]) == EXIT_OK and len(calls) == 1
    monkeypatch.setenv("RUNOUT_MAX_PARTICLE_STEPS", str(corner * 10))
    assert main(argv) == EXIT_OK and len(calls) == 2


def test_a_prediction_is_admitted_run_by_run(tmp_path, monkeypatch, capsys):
    from api_schemas.calibration import PredictionRequest
    from runout.calibration.prediction import prediction_items, prediction_request

    calls = []
    monkeypatch.setattr("runout.calibration.local.predict_locally",
                        lambda calibration, request, out, jobs, log=None: calls.append(request) or {"quantities": []})
    folder = tmp_path / "cal"
    folder.mkdir()
    calibration = {"parameters": [{"path": K_N, "scale": "log"}], "posterior_samples": [[2e4], [4e4], [8e4]]}
    (folder / "calibration.json").write_text(json.dumps(calibration))
    (tmp_path / "target.json").write_text(json.dumps(tiny(outputs=["runout"])))
    request = PredictionRequest.model_validate({"scene": tiny(outputs=["runout"]), "posterior_samples": 2,
                                                "seeds_per_sample": 2})
    steps = sorted(steps_of(prediction_request(request, item)) for item in prediction_items(calibration, request))
    argv = ["predict", str(folder), str(tmp_path / "target.json"), "--samples", "2", "--seeds", "2",
            "--out", str(tmp_path / "pred"), "--quiet"]
    monkeypatch.setenv("RUNOUT_MAX_PARTICLE_STEPS", str(steps[-1] - 1))  # the dearest draw does not fit
    assert refused(argv, capsys).startswith("runout: error: posterior draw ")
    monkeypatch.setenv("RUNOUT_MAX_PARTICLE_STEPS", str(sum(steps) - 1))  # each fits, all four not
    assert "posterior_samples: particle-steps of the whole prediction" in refused(argv, capsys)
    assert calls == [] and not (tmp_path / "pred").exists()
    assert main([*argv, "--ignore-limits"]) == EXIT_OK and len(calls) == 1


# --- runout submit --label / --notify-url ---------------------------------------------

@pytest.fixture
def service(tmp_path):
    from service import auth, webhooks
    from service.settings import Settings

    settings = Settings(data_dir=tmp_path / ".runout", webhook_allowed_hosts=["127.0.0.1"])
    with LiveServer(settings) as live:
        store = live.app.state.store
        webhooks.rotate_secret(store, "team-a")
        yield live, auth.issue_key(store, "team-a")


def test_submit_sets_labels_and_the_webhook(service, tmp_path, capsys):
    live, key = service
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(tiny()))
    common = [str(scene), "--url", live.url, "--api-key", key, "--json"]
    assert main(["submit", *common, "--label", "project=dam-7", "--label", "stage.v2=a=b",
                 "--notify-url", "http://127.0.0.1:9/hook"]) == EXIT_OK
    job = json.loads(capsys.readouterr().out)["job"]
    assert job["labels"] == {"project": "dam-7", "stage.v2": "a=b"}  # the value is the text after the first =
    assert job["notify"]["url"] == "http://127.0.0.1:9/hook" and job["notify"]["state"] == "pending"
    stored = live.app.state.store.get_job(job["id"])
    assert stored.labels == job["labels"] and stored.request["notify"] == {"url": "http://127.0.0.1:9/hook"}
    # a --label overrides a label of the scene file, the others stay
    scene.write_text(json.dumps({**tiny(), "labels": {"project": "weir", "owner": "me"}}))
    assert main(["submit", *common, "--label", "project=dam-7"]) == EXIT_OK
    assert json.loads(capsys.readouterr().out)["job"]["labels"] == {"project": "dam-7", "owner": "me"}


@pytest.mark.parametrize("args, named", [
    (["--label", "Project=x"], "labels.Project"),
    (["--label", "k=" + "v" * 257], "labels.k"),
    (["--notify-url", "ftp://example.com/x"], "notify.url"),
])
def test_a_bad_label_or_url_is_refused_before_anything_is_sent(args, named, tmp_path, capsys):
    err = refused(["submit", "--preset", "paper-mono-a1.1", "--url", "http://127.0.0.1:9", *args], capsys)
    assert f"\n  {named}" in err or f"  {named}:" in err, err  # refused locally, naming the field


def test_a_label_without_a_value_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["submit", "--preset", "paper-mono-a1.1", "--label", "project"])
    assert stop.value.code == 2 and "expected KEY=VALUE" in capsys.readouterr().err
