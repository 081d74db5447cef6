"""README.md's snippets, run as written (issue 31 section 2): an integrator copies them, so a
broken one (an undefined variable, a renamed command or file, a stale file list) fails here.

The blocks meant to run carry the comment `<!-- test: NAME ... -->` on the line before their
fence: `console`, `curl` and `python`. What the tests substitute, and nothing else:

- console: `/tmp/` becomes this test's folder; each `$ ` line runs with bash in a folder of
  its own, `runout` being this checkout's `python -m runout.interfaces.cli`. The fast test writes a tiny
  scene over the preset's scene.json before `runout run scene.json ...` (the preset takes
  about 20 s on 2 cores: the slow test runs `runout run --preset ...` as written).
- curl: the line `URL=http://127.0.0.1:8000; ...` gets the live server's URL.
- python: the string "http://127.0.0.1:8000" becomes the live server's URL.

The curl and python blocks run in the folder of a real `runout serve` subprocess (which
writes `.runout/local-api-key` there, as the README says) with the real engine on the preset,
so they are slow; the fast tests check them statically (Python: every name it reads is bound
or a builtin; bash: `bash -n`, and every `$VAR` is set in the block, which runs under `set -u`).
"""

from __future__ import annotations

import ast
import builtins
import json
import os
import re
import shlex
import shutil
import subprocess
import symtable
import sys
from pathlib import Path

import httpx
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "service"))
from service_support import free_port, http_ready, tiny_request, wait_until  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
README_URL = "http://127.0.0.1:8000"
MARKED = ("console", "curl", "python")


def readme_blocks() -> dict[str, str]:
    """The marked fenced blocks of README.md by name (a marker must sit right above a fence)."""
    lines = README.read_text().splitlines()
    blocks = {}
    for i, line in enumerate(lines):
        match = re.match(r"<!-- test: (\w+)", line)
        if match:
            assert lines[i + 1].startswith("```"), f"README.md:{i + 1}: `{line}` is not right above a fence"
            end = next(j for j in range(i + 2, len(lines)) if lines[j].startswith("```"))
            blocks[match.group(1)] = "\n".join(lines[i + 2:end]) + "\n"
    return blocks


def console_entries() -> list[tuple[str, list[str]]]:
    """The console block's `$ ` commands (without their `# comment`), each with the lines it prints."""
    entries: list[tuple[str, list[str]]] = []
    for line in readme_blocks()["console"].splitlines():
        if line.startswith("$ "):
            entries.append((re.sub(r"\s+#.*$", "", line[2:]), []))
        else:
            entries[-1][1].append(line)
    return entries


def console(command: str) -> tuple[str, list[str]]:
    """The README's console line that reads exactly `command`, and what it prints there."""
    found = [entry for entry in console_entries() if entry[0] == command]
    assert len(found) == 1, f"README.md's console block has no line `$ {command}` (or more than one)"
    return found[0]


def unbound_names(code: str) -> set[str]:
    """Names the code reads that nothing in it binds and that are not builtins."""
    top = symtable.symtable(code, "<README>", "exec")
    bound = {s.get_name() for s in top.get_symbols() if s.is_assigned() or s.is_imported()}
    missing: set[str] = set()

    def walk(table) -> None:
        for s in table.get_symbols():
            own = s.is_assigned() or s.is_imported() or s.is_parameter()
            if s.is_referenced() and not own and (table is top or s.is_global()):
                if s.get_name() not in bound and not hasattr(builtins, s.get_name()):
                    missing.add(s.get_name())
        for child in table.get_children():
            walk(child)
    walk(top)
    return missing


def unset_shell_variables(script: str) -> set[str]:
    """`$VAR` / `${VAR}` the script reads that it never assigns (`VAR=` at a line's start or after `;`)."""
    read = set(re.findall(r"\$\{?([A-Za-z_][A-Za-z0-9_]*)", script))
    assigned = set(re.findall(r"(?:^|;)\s*([A-Za-z_][A-Za-z0-9_]*)=", script, flags=re.M))
    return read - assigned


def python_path() -> str:
    """PYTHONPATH with this checkout first (a subprocess runs elsewhere than the checkout)."""
    return os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))


def with_url(block: str, url: str) -> str:
    """The curl block with its `URL=` line pointing at `url` (the only change)."""
    assert block.count(f"URL={README_URL};") == 1, "the curl block sets URL= on one line"
    return block.replace(f"URL={README_URL};", f"URL={url};")


@pytest.fixture
def shell(tmp_path):
    """run(command) with bash in tmp_path/work, `runout` this checkout's CLI, /tmp/ -> tmp_path/."""
    bin_dir, work = tmp_path / "bin", tmp_path / "work"
    bin_dir.mkdir()
    work.mkdir()
    wrapper = bin_dir / "runout"
    wrapper.write_text(f'#!/bin/sh\nexec {shlex.quote(sys.executable)} -m runout.interfaces.cli "$@"\n')
    wrapper.chmod(0o755)
    env = {**os.environ, "PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}", "PYTHONPATH": python_path()}

    def run(command: str, timeout_s: float = 300, **extra_env: str) -> subprocess.CompletedProcess:
        command = command.replace("/tmp/", f"{tmp_path}/")
        done = subprocess.run(["bash", "-euo", "pipefail", "-c", command], cwd=work, env={**env, **extra_env},
                              capture_output=True, text=True, timeout=timeout_s)
        assert done.returncode == 0, f"$ {command}\nexit {done.returncode}\n{done.stdout}\n{done.stderr}"
        return done
    run.tmp, run.work = tmp_path, work
    return run


def listed(printed: list[str]) -> set[str]:
    return {name for line in printed for name in line.split()}


def shape(line: str) -> str:
    """A printed line with its numbers blanked (the figures depend on the host)."""
    return re.sub(r"-?\d+(\.\d+)?(e[+-]\d+)?", "#", line)


# -- fast: the marks, the static checks, the console's cheap lines -------------------------

def test_the_readme_marks_the_blocks_it_means_to_run():
    assert set(readme_blocks()) == set(MARKED)


def test_the_static_checks_catch_an_undefined_variable():
    """The checks below are not vacuous: the README's old Python snippet used `api_key`
    without setting it, and its old curl block read `$ID` unset."""
    assert unbound_names('with RunoutClient("u", api_key) as c:\n    print(c, [x for x in c])\n') == \
        {"RunoutClient", "api_key"}
    assert unset_shell_variables('KEY=$(cat k)\ncurl -H "$KEY" $URL/v1/simulations/$ID\n') == {"URL", "ID"}


def test_the_python_snippet_binds_every_name_it_reads():
    code = readme_blocks()["python"]
    ast.parse(code)
    assert unbound_names(code) == set()
    assert code.count(f'"{README_URL}"') == 1, "the snippet names the service's URL once"


def test_the_curl_block_is_bash_and_sets_every_variable_it_reads():
    block = readme_blocks()["curl"]
    assert subprocess.run(["bash", "-n"], input=block, text=True).returncode == 0
    assert unset_shell_variables(block) == set()
    with_url(block, "http://elsewhere:1")


def test_the_cheap_console_lines_run_as_written(shell):
    """`runout presets`, a preset as a scene file, `runout run scene.json --out ...` (on a
    tiny scene) with the README's file list, and `runout verify`."""
    names = shell(console("runout presets")[0]).stdout
    for preset in ("paper-mono-a1.1", "paper-mono-a1.1-hertz"):
        assert re.search(rf"^{re.escape(preset)}\s", names, flags=re.M), f"{preset} is not listed"
    shell(console("runout presets paper-mono-a1.1 > scene.json")[0])
    scene = json.loads((shell.work / "scene.json").read_text())
    assert scene["scene"]["particles"]["count"] == 500 and "run" in scene

    (shell.work / "scene.json").write_text(json.dumps(tiny_request()))
    shell(console("runout run scene.json --out /tmp/y")[0], timeout_s=180)
    _, printed = console("ls /tmp/x; ls /tmp/x/plots")
    out = shell.tmp / "y"
    assert {p.name for p in out.iterdir()} | {p.name for p in (out / "plots").iterdir()} == listed(printed)

    shell(console("runout verify")[0], timeout_s=300)


# -- slow: the preset on the command line, and the service blocks against `runout serve` ----

@pytest.mark.slow
def test_the_preset_run_prints_what_the_readme_shows(shell):
    """`runout run --preset paper-mono-a1.1 --out /tmp/x` prints the README's lines (their
    figures aside), writes the files `ls` shows, and the `--json | jq` line prints its run-out
    (a second run, on the packing the first one settled)."""
    settled = {"RUNOUT_SETTLED_CACHE_DIR": str(shell.tmp / "settled")}
    command, printed = console("runout run --preset paper-mono-a1.1 --out /tmp/x")
    lines = [shape(line) for line in shell(command, timeout_s=400, **settled).stdout.splitlines()]
    expected = [shape(line) for line in printed]
    at = 0
    for line in expected:  # the README's lines, in its order, among what the run prints
        assert line in lines[at:], f"the run does not print a line like `{line}`:\n" + "\n".join(lines)
        at = lines.index(line, at) + 1

    command, printed = console("ls /tmp/x; ls /tmp/x/plots")
    assert listed(shell(command).stdout.splitlines()) == listed(printed)

    final_m = json.loads((shell.tmp / "x" / "result.json").read_text())["runout"]["final_m"]
    command, _ = console("runout run --preset paper-mono-a1.1 --out /tmp/x --json | jq .runout.final_m")
    if shutil.which("jq") is None:
        pytest.skip("jq is not installed: the README's `--json | jq` line is not run")
    shutil.rmtree(shell.tmp / "x")
    assert float(shell(command, timeout_s=400, **settled).stdout) == pytest.approx(final_m, rel=1e-12)


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """`runout serve --port P` as a real subprocess in its own folder: (url, folder, key)."""
    from service_support import stop_process

    folder = tmp_path_factory.mktemp("serve")
    env = {k: v for k, v in os.environ.items() if not k.startswith("RUNOUT_") or k == "RUNOUT_CACHE_DIR"}
    env.update(PYTHONPATH=python_path(), RUNOUT_WORKER_CONCURRENCY="2", PYTHONUNBUFFERED="1")
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    with open(folder / "serve.log", "ab") as log:
        process = subprocess.Popen([sys.executable, "-m", "runout.interfaces.cli", "serve", "--port", str(port)], cwd=folder,
                                   env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        wait_until(lambda: http_ready(url) or process.poll() is not None, 90, 0.2, "runout serve")
        assert process.poll() is None, (folder / "serve.log").read_text()
        yield url, folder, (folder / ".runout" / "local-api-key").read_text().strip()
    finally:
        stop_process(process)


def is_file_of(path: Path, signature: bytes) -> bool:
    return path.is_file() and path.read_bytes()[:len(signature)] == signature


@pytest.mark.slow
def test_the_curl_block_runs_as_written(served, tmp_path):
    url, folder, key = served
    env = {**os.environ, "TMPDIR": str(tmp_path)}  # where its `mktemp -d` lands
    done = subprocess.run(["bash", "-euo", "pipefail", "-c", with_url(readme_blocks()["curl"], url)], cwd=folder,
                          env=env, capture_output=True, text=True, timeout=400)
    assert done.returncode == 0, f"{done.stdout}\n{done.stderr}\n{(folder / 'serve.log').read_text()}"
    [work] = [p for p in tmp_path.iterdir() if p.is_dir()]
    scene = json.loads((work / "scene.json").read_text())
    assert scene["scene"]["particles"]["count"] == 500
    [h5] = list(work.glob("runout-*.h5"))
    assert is_file_of(h5, b"\x89HDF\r\n\x1a\n") and is_file_of(work / "vy.png", b"\x89PNG\r\n\x1a\n")
    assert '"final_m"' in done.stdout and '"state"' in done.stdout
    job_id = h5.stem.removeprefix("runout-")
    gone = httpx.get(f"{url}/v1/simulations/{job_id}", headers={"Authorization": f"Bearer {key}"}, timeout=10)
    assert gone.status_code == 404, "the block's last line removes the ended job"
    assert not (folder / "scene.json").exists(), "the block leaves nothing where the service runs"


@pytest.mark.slow
def test_the_python_snippet_runs_as_written(served):
    url, folder, _ = served
    code = readme_blocks()["python"].replace(f'"{README_URL}"', f'"{url}"')
    done = subprocess.run([sys.executable, "-"], input=code, cwd=folder, capture_output=True, text=True,
                          timeout=400, env={**os.environ, "PYTHONPATH": python_path()})
    assert done.returncode == 0, f"{done.stdout}\n{done.stderr}"
    *fractions, summary = done.stdout.splitlines()
    assert fractions and float(fractions[-1]) == 1.0
    assert float(summary.split()[0]) > 0
    assert is_file_of(folder / "run.h5", b"\x89HDF\r\n\x1a\n")
