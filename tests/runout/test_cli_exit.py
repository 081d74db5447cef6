"""`runout` as a program ends through cli_common.exit_quickly: output complete, exit
handlers run, the status kept; main(argv) with arguments returns as before."""

import json
import subprocess
import sys

from runout.interfaces.cli import main


def program(*code_lines: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", "\n".join(code_lines)], capture_output=True, text=True,
                          timeout=120)


def test_output_is_flushed_and_exit_handlers_run():
    res = program("import atexit, sys", "import runout.interfaces.cli",
                  "atexit.register(lambda: print('handler ran', file=sys.stderr))",
                  "sys.argv = ['runout', 'presets', '--json']", "runout.interfaces.cli.main()",
                  "print('not reached')")
    assert res.returncode == 0, res.stderr
    assert "paper-mono-a1.1" in json.dumps(json.loads(res.stdout))
    assert "handler ran" in res.stderr and "not reached" not in res.stdout


def test_status_of_a_refused_request_is_kept():
    res = subprocess.run([sys.executable, "-m", "runout.interfaces.cli", "run", "--preset", "no-such", "--out", "/nonexistent/x"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "unknown preset" in res.stderr


def test_main_with_arguments_returns(capsys):
    assert main(["presets"]) == 0
    assert "paper-mono-a1.1" in capsys.readouterr().out
