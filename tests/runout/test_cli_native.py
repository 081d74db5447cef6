"""The `runout` command line as a user and a script meet it: version, help, --json, --set,
one-line errors with documented exit codes, progress lines off a terminal."""

from __future__ import annotations

import argparse
import io
import json
import socket
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import pytest

from api_schemas import StudyRequest
from runout.interfaces.cli import (EXIT_BAD_INPUT, EXIT_UNREACHABLE, build_parser, load_request, main, parse_assignment)
from runout.interfaces.cli_progress import JobProgress, LineProgress
from runout.pipeline import Progress

from .scenes import tiny

REPO = Path(__file__).resolve().parents[2]


def runout(*args, cwd=None, stdin=None):
    return subprocess.run([sys.executable, "-m", "runout.interfaces.cli", *map(str, args)], cwd=cwd or REPO,
                          capture_output=True, text=True, timeout=300, input=stdin)


def one_error_line(done) -> str:
    """stderr is one `runout: error:` line, no traceback; stdout is empty."""
    assert "Traceback" not in done.stderr, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("runout: error: "), done.stderr
    assert done.stdout == ""
    return lines[0]


@pytest.fixture
def scene(tmp_path):
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(tiny()))
    return path


# -- version, help, exit codes ----------------------------------------------------------

def test_version_comes_from_the_package_metadata(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"runout {version('runout')}"


def _parsers(parser: argparse.ArgumentParser, name="runout"):
    yield name, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub_name, sub in action.choices.items():
                yield from _parsers(sub, f"{name} {sub_name}")


def test_every_subcommand_and_option_has_help():
    seen = set()
    for name, parser in _parsers(build_parser()):
        seen.add(name)
        for action in parser._actions:
            if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
                if isinstance(action, argparse._SubParsersAction):
                    for choice in action._choices_actions:
                        assert choice.help, f"{name} {choice.dest}: no help"
                continue
            assert action.help and action.help != argparse.SUPPRESS, f"{name} {action.dest}: no help"
    assert {"runout run", "runout study", "runout presets", "runout submit", "runout serve", "runout worker",
            "runout keys", "runout keys create"} <= seen


def test_the_exit_codes_are_in_the_help_epilog(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "exit status:" in out
    for code, words in ((0, "success"), (1, "failed"), (2, "bad input"), (3, "could not be reached")):
        assert any(line.strip().startswith(f"{code} ") and words in line for line in out.splitlines()), out


# -- user errors: one line, exit 2 (bad input) or 3 (unreachable) -----------------------------

def test_out_pointing_at_a_file(scene, tmp_path):
    target = tmp_path / "taken"
    target.write_text("mine")
    done = runout("run", scene, "--out", target)
    assert done.returncode == EXIT_BAD_INPUT
    assert "exists and is not a directory" in one_error_line(done)
    assert target.read_text() == "mine"


def test_scene_path_that_is_a_directory(tmp_path):
    done = runout("run", tmp_path, "--out", tmp_path / "o")
    assert done.returncode == EXIT_BAD_INPUT
    assert "is a directory" in one_error_line(done)


def test_scene_that_is_not_utf8(tmp_path):
    bad = tmp_path / "latin1.json"
    bad.write_bytes(json.dumps({"note": "Schüttgut"}, ensure_ascii=False).encode("latin-1"))
    done = runout("run", bad, "--out", tmp_path / "o")
    assert done.returncode == EXIT_BAD_INPUT
    assert "not UTF-8" in one_error_line(done)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]  # closed on exit: nothing listens there


@pytest.mark.parametrize("extra", [[], ["--wait", "--json"]])
def test_submit_to_a_server_that_is_down(extra, tmp_path):
    url = f"http://127.0.0.1:{free_port()}"
    done = runout("submit", "--preset", "paper-mono-a1.1", "--url", url, "--api-key", "rk_x_y", *extra)
    assert done.returncode == EXIT_UNREACHABLE
    line = one_error_line(done)
    assert "cannot reach the service" in line and url in line


def test_submit_out_without_wait_is_bad_input(tmp_path):
    done = runout("submit", "--preset", "paper-mono-a1.1", "--out", tmp_path / "o", "--url", "http://127.0.0.1:9")
    assert done.returncode == EXIT_BAD_INPUT
    assert "--wait" in one_error_line(done)


# -- --set ------------------------------------------------------------------------------------

@pytest.mark.parametrize("text, path, value", [
    ("run.end_time_s=0.5", ["run", "end_time_s"], 0.5),
    ("run.seeds=[2, 3]", ["run", "seeds"], [2, 3]),
    ("run.stop_at_rest=false", ["run", "stop_at_rest"], False),
    ("scene.particles.psd.kind=monodisperse", ["scene", "particles", "psd", "kind"], "monodisperse"),
    ("a.b=x=y", ["a", "b"], "x=y"),
])
def test_set_values_are_json_when_they_parse_else_strings(text, path, value):
    assert parse_assignment(text) == (path, value)


def test_set_on_a_preset_is_validated_like_a_file():
    request = load_request("paper-mono-a1.1", None, overrides=[parse_assignment("run.end_time_s=0.5"),
                                                                parse_assignment("run.seeds=[2, 3]")])
    assert request.run.end_time_s == 0.5 and request.run.seeds == [2, 3]
    study = load_request("paper-mono-a1.1", None, model=StudyRequest,
                         overrides=[parse_assignment("run.end_time_s=0.4")])
    assert study.run.end_time_s == 0.4


@pytest.mark.parametrize("assignment, named", [
    ("run.end_time_s=-1", "run.end_time_s: Input should be greater than 0"),
    ("run.end_time_s=soon", "run.end_time_s: Input should be a valid number"),
    ("run.end_tim_s=0.5", "run.end_tim_s: Extra inputs are not permitted"),
    ("scene.particles.count.x=3", "scene.particles.count is 500, not an object"),
    ("run.seeds.7=1", "is not an index"),
])
def test_a_bad_set_names_the_path(assignment, named, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["run", "--preset", "paper-mono-a1.1", "--set", assignment, "--out", str(tmp_path / "o")])
    assert exc.value.code == EXIT_BAD_INPUT
    assert named in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_a_malformed_set_is_a_usage_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["run", "--preset", "paper-mono-a1.1", "--set", "run.end_time_s", "--out", str(tmp_path / "o")])
    assert exc.value.code == 2
    assert "PATH=VALUE" in capsys.readouterr().err


# -- --json and progress lines ------------------------------------------------------------------

def test_run_json_set_and_progress_lines(scene, tmp_path):
    """The tiny scene shortened by --set; stdout is result.json alone, stderr whole lines."""
    out = tmp_path / "o"
    done = runout("run", scene, "--out", out, "--json", "--set", "run.end_time_s=0.1",
                  "--set", "run.output_interval_s=0.05")
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)  # nothing else on stdout
    assert summary == json.loads((out / "result.json").read_text())
    assert summary["runout"]["time_s"][-1] == pytest.approx(0.1, abs=1e-3)  # to the step
    assert "\r" not in done.stderr
    lines = done.stderr.splitlines()
    assert all(line.startswith("runout: ") for line in lines), lines
    settling = [line for line in lines if line.startswith("runout: settling")]
    collapse = [line for line in lines if line.startswith("runout: collapse")]
    assert settling and all("(max 1 s)" in line and "/0.1 s" not in line for line in settling)
    assert all("/0.1 s" in line for line in collapse)
    assert lines[-1].startswith("runout: done")


def test_scene_from_standard_input_and_presets_json(tmp_path, capsys):
    assert main(["presets", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert {p["name"] for p in listed} >= {"paper-mono-a1.1", "paper-poly-a2.2"}
    assert all(p["description"] for p in listed)
    assert main(["presets", "paper-mono-a1.1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["scene"]["particles"]["count"] == 500
    bad = runout("run", "-", "--out", tmp_path / "o", stdin="{not json")
    assert bad.returncode == EXIT_BAD_INPUT and "- is not valid JSON" in one_error_line(bad)


def progress(fraction, t, phase, end=0.3):
    return Progress(fraction, t, end, int(fraction * 1000), 1.0, 2.0, phase)


def test_line_progress_one_line_per_phase_and_interval():
    clock = iter([0.0, 0.1, 0.2, 6.0, 6.1, 6.2, 6.3]).__next__
    stream = io.StringIO()
    lines = LineProgress(stream, settling_max_s=1.0, interval_s=5.0, clock=clock)
    lines(progress(0.0, 0.0, "settling"))    # phase start: a line
    lines(progress(0.1, 0.2, "settling"))    # within the interval: none
    lines(progress(0.2, 0.469, "settling"))  # none
    lines(progress(0.3, 0.47, "settling"))   # 6 s on: a line
    lines(progress(0.4, 0.05, "collapse"))   # phase start: a line
    lines(progress(0.5, 0.10, "collapse"))   # none
    lines(progress(1.0, 0.3, "collapse"))    # the end: a line
    text = stream.getvalue()
    assert "\r" not in text
    got = text.splitlines()
    assert len(got) == 4, got
    assert got[0].startswith("runout: settling t=0.000 s (max 1 s)")
    assert got[1].startswith("runout: settling t=0.470 s (max 1 s)") and "/0.3" not in got[1]
    assert got[2].startswith("runout: collapse t=0.050/0.3 s")
    assert got[3].startswith("runout: done: t=0.300 s")


def test_job_progress_off_a_terminal_is_lines_on_state_change():
    clock = iter([0.0, 1.0, 2.0, 3.0]).__next__
    stream = io.StringIO()
    show = JobProgress(stream, interval_s=5.0, clock=clock)
    for state, f in (("queued", 0.0), ("running", 0.1), ("running", 0.2), ("succeeded", 1.0)):
        show({"state": state, "progress": {"fraction": f, "eta_s": None}})
    got = stream.getvalue().splitlines()
    assert "\r" not in stream.getvalue()
    assert [line.split()[1] for line in got] == ["queued", "running", "succeeded"]
