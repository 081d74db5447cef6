"""`runout verify`: the Chung & Ooi (2011) suite from the command line, as a script meets it
(`python -m runout.interfaces.cli`, as tests/runout/test_cli_native.py runs it): the JSON document, the
table, the exit status."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from engine.verification import chung_ooi
from runout.interfaces.cli import EXIT_FAILED, EXIT_OK, main

REPO = Path(__file__).resolve().parents[2]


def runout(*args):
    return subprocess.run([sys.executable, "-m", "runout.interfaces.cli", *map(str, args)], cwd=REPO,
                          capture_output=True, text=True, timeout=300)


def test_verify_json_is_the_records_alone_and_exits_0():
    done = runout("verify", "--json")
    assert done.returncode == EXIT_OK, done.stderr
    document = json.loads(done.stdout)  # stdout is the one document and nothing else
    assert list(document) == ["tests"]
    tests = document["tests"]
    assert len(tests) >= 20
    for record in tests:
        assert tuple(record) == chung_ooi.RECORD_KEYS
        assert record["passed"] is (None if record["tolerance"] is None else True)
    assert "Traceback" not in done.stderr


def test_verify_prints_one_line_a_test(capsys):
    assert main(["verify"]) == EXIT_OK
    lines = capsys.readouterr().out.splitlines()
    body = [line for line in lines[1:] if line.split()[-1] in ("PASS", "FAIL", "INFO")]
    assert len(body) == len(lines) - 2  # a header, one line a test, the count
    assert all(line.split()[-1] in ("PASS", "INFO") for line in body)
    assert "checked tests passed" in lines[-1]


def test_a_failing_test_exits_1(monkeypatch, capsys):
    failing = {"name": "x", "inputs": {}, "measured": {"t": 2.0}, "analytic": {"t": 1.0}, "relative_error": 1.0,
               "tolerance": 0.01, "passed": False, "note": None}
    info = dict(failing, name="y", tolerance=None, passed=None)
    monkeypatch.setattr(chung_ooi, "run_all", lambda: [info, failing])
    assert main(["verify"]) == EXIT_FAILED
    assert capsys.readouterr().out.splitlines()[2].endswith("FAIL")
    monkeypatch.setattr(chung_ooi, "run_all", lambda: [info])
    assert main(["verify", "--json"]) == EXIT_OK  # information alone is not a failure
    assert json.loads(capsys.readouterr().out) == {"tests": [info]}
