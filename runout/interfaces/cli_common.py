"""What every `runout` verb shares: exit statuses, reading a scene (file, preset, --set),
the output folder, JSON on stdout, progress while working, bad input as one line.

Imported by runout.interfaces.cli (local verbs) and runout.interfaces.cli_service (service verbs), so that the
two import one way: cli -> cli_service -> cli_common.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from pathlib import Path

from pydantic import ValidationError

EXIT_OK = 0
EXIT_FAILED = 1  # the run or job failed, or the service refused for another reason than the input
EXIT_BAD_INPUT = 2  # arguments, scene file, --set, --out, limits (argparse's own errors are 2 as well)
EXIT_UNREACHABLE = 3  # `submit`: no answer from the service (connection refused, DNS, timeout)
EXIT_INTERRUPTED = 130  # Ctrl-C

EPILOG = f"""\
exit status:
  {EXIT_OK}    success
  {EXIT_FAILED}    the run or the job failed (a guard tripped, the job failed or was cancelled),
       or the service refused for another reason than the input (auth, rate limit, 5xx)
  {EXIT_BAD_INPUT}    bad input: arguments, the scene file, a --set, --out, a request beyond the limits
  {EXIT_UNREACHABLE}    submit: the service could not be reached (down, wrong --url, timeout)
  {EXIT_INTERRUPTED}  interrupted (Ctrl-C)

Errors are one line on stderr starting `runout: error:`; with --json, stdout carries the
JSON document and nothing else. `runout COMMAND --help` describes each command."""


#: What a run imports only to write its result, imported beside its step loop: the result's
#: models, the writers, and matplotlib (about 0.4 s) with the plots, last; then a first
#: throwaway figure is drawn (runout.writers.plots.warm_up).
PRELOADED_MODULES = ("api_schemas.result", "runout.writers.h5md", "runout.writers.csv_tables",
                     "runout.writers.result_json", "runout.writers.vtk", "runout.writers.vtk_ahead",
                     "runout.writers.plots")


def preload_once_stepping(progress, load_observables: bool = False):
    """`progress`, wrapped so that its first event (the run's first stepped chunk) starts a
    thread that loads the observables' machine code (with `load_observables`, for a run told
    so: runout.pipeline.run_request's observables_loaded_beside; the collapse's first output
    is their first call), imports PRELOADED_MODULES and warms matplotlib up: the engine's step
    loop releases the GIL, so on a machine with a free core this costs no wall time
    (docs/benchmarks.md, "Why the product path is as it is: imports beside the step loop").
    Started any earlier it would share the GIL with
    the imports and the kernel load before the stepping, which hold it (the same section). Also
    given with --quiet (progress None), where it only starts the thread. A run that fails
    first leaves it unused. The run's own thread may import one of the modules meanwhile:
    Python's import lock makes it wait for the module, never see half of it."""
    import importlib
    import threading

    from runout.gil import restore_switch_interval, shorten_switch_interval

    started = []

    def load() -> None:
        # hand the GIL back promptly each time the run's thread returns from the step loop
        shorten_switch_interval()
        try:
            if load_observables:
                importlib.import_module("runout.pipeline").load_observables()
            for name in PRELOADED_MODULES:
                importlib.import_module(name)
            importlib.import_module("runout.writers.plots").warm_up()
        finally:
            restore_switch_interval()

    def forward(event) -> None:
        if not started:
            started.append(threading.Thread(target=load, name="preload", daemon=True))
            started[0].start()
        if progress is not None:
            progress(event)

    return forward


def exit_quickly(status: int) -> None:
    """End a finished command-line process now, without the interpreter's teardown.

    Tearing down the modules a run loads (numba and LLVM, pydantic, h5py, matplotlib)
    takes 0.3-0.5 s of CPU after the answer is written, a tenth of a seed run. Every
    exit handler still runs (atexit: logging, temporary folders, multiprocessing's
    children, coverage) and both streams are flushed; only when another thread is alive
    (a server's, a pool's) does the process exit the ordinary way instead.
    """
    import atexit
    import os
    import threading

    if threading.active_count() > 1:
        raise SystemExit(status)
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe or stream: nothing more to say
            pass
    os._exit(status)


def fail(message: str, code: int = EXIT_BAD_INPUT) -> None:
    print(f"runout: error: {message}", file=sys.stderr)
    raise SystemExit(code)


def describe_validation_error(error: ValidationError) -> str:
    """One line per refused field: `path: message` (and where an unknown field belongs)."""
    from api_schemas.misplaced import misplaced_hint

    lines = []
    for e in error.errors(include_url=False):
        path = ".".join(str(p) for p in e["loc"]) or "(body)"
        hint = misplaced_hint(path) if e["type"] == "extra_forbidden" else None
        lines.append(f"{path}: {e['msg']}" + (f": {hint}" if hint else ""))
    return "invalid scene:\n  " + "\n  ".join(lines)


def parse_assignment(text: str) -> tuple[list[str], object]:
    """`--set a.b.c=VALUE`: the dotted path and the value, parsed as JSON when it parses
    (0.5, true, null, [1,2], {"k": 1}), else kept as the string."""
    path, sep, raw = text.partition("=")
    parts = path.strip().split(".")
    if not sep or not all(p.strip() for p in parts):
        raise argparse.ArgumentTypeError(f"expected DOTTED.PATH=VALUE (e.g. run.end_time_s=0.5), got {text!r}")
    try:
        value = json.loads(raw)
    except ValueError:
        value = raw
    return [p.strip() for p in parts], value


def parse_label(text: str) -> tuple[str, str]:
    """`--label KEY=VALUE`: the key and the value, always a string (the model checks both)."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE (e.g. project=dam-7), got {text!r}")
    return key.strip(), value


def apply_overrides(data, assignments) -> None:
    """Set each (path, value) of `--set` in the request's JSON, creating missing objects;
    a list is indexed by a number. Validation comes after, as for a file."""
    for parts, value in assignments:
        node = data
        for depth, part in enumerate(parts):
            where = ".".join(parts[:depth]) or "(body)"
            last = depth == len(parts) - 1
            if isinstance(node, dict):
                if last:
                    node[part] = value
                else:
                    if node.get(part) is None:  # missing (or null): an object to fill
                        node[part] = {}
                    node = node[part]
            elif isinstance(node, list):
                if not (part.isdigit() and int(part) < len(node)):
                    fail(f"--set {'.'.join(parts)}: {where} is a list of {len(node)}; "
                          f"{part!r} is not an index in it")
                index = int(part)
                if last:
                    node[index] = value
                else:
                    node = node[index]
            else:
                fail(f"--set {'.'.join(parts)}: {where} is {json.dumps(node)}, not an object")


def read_scene_file(scene_file: str):
    """The JSON of a scene file (`-`: standard input); every way it can be unreadable is one line."""
    try:
        raw = sys.stdin.buffer.read() if scene_file == "-" else Path(scene_file).read_bytes()
    except FileNotFoundError:
        fail(f"scene file not found: {scene_file}")
    except IsADirectoryError:
        fail(f"{scene_file} is a directory, not a scene file")
    except OSError as exc:
        fail(f"cannot read {scene_file}: {exc.strerror or exc}")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        fail(f"{scene_file} is not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start}); "
              f"save it as UTF-8 JSON")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        fail(f"{scene_file} is not valid JSON: {exc}")


def load_request(preset: str | None, scene_file: str | None, model=None, overrides=()):
    """The request from a preset name or a scene file (exactly the API's request body),
    with the `--set` overrides applied, validated as a whole."""
    from api_schemas import SimulationRequest, get_preset, preset_names

    model = model or SimulationRequest
    if (preset is None) == (scene_file is None):
        fail("give exactly one of --preset NAME or SCENE.json")
    if preset is not None:
        if preset not in preset_names():
            fail(f"unknown preset {preset!r}; choose one of: {', '.join(preset_names())}")
        request = get_preset(preset)
        if model is SimulationRequest and not overrides:
            return request
        data = request.as_json()
    else:
        data = read_scene_file(scene_file)
    if overrides:
        if not isinstance(data, dict):
            fail(f"{scene_file}: the scene is {type(data).__name__}, not a JSON object; --set needs one")
        apply_overrides(data, overrides)
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        fail(describe_validation_error(exc))


def prepare_out(out: str, create: bool = True) -> Path:
    """The output directory, created if missing; a file in the way is bad input."""
    path = Path(out)
    if path.exists() and not path.is_dir():
        fail(f"--out {out}: exists and is not a directory")
    if create:
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            fail(f"--out {out}: cannot create the directory: {exc.strerror or exc}")
    return path


def print_json(document) -> None:
    sys.stdout.write(json.dumps(document, indent=2) + "\n")
    sys.stdout.flush()


@contextlib.contextmanager
def working(args, request):
    """The progress callback for a local run or study (None with --quiet), closed at the end;
    with --json, anything printed meanwhile goes to stderr: stdout is the document alone."""
    from runout.interfaces.cli_progress import make_progress

    progress = make_progress(args.quiet, _settling_max(request))
    try:
        with contextlib.redirect_stdout(sys.stderr) if args.json else contextlib.nullcontext():
            yield progress
    finally:
        if progress is not None:
            progress.close()


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _settling_max(request) -> float | None:
    settling = getattr(getattr(request, "run", None), "settling", None)
    return getattr(settling, "max_time_s", None)


SET_HELP = ("change one field of the scene before it is validated, e.g. --set run.end_time_s=0.5 or "
            "--set 'run.seeds=[2,3]'; any dotted path of the request; VALUE is JSON if it parses, "
            "else a string; repeatable, applied in order")


def add_scene_arguments(parser: argparse.ArgumentParser, what: str = "scene file (the API's request body, "
                        "JSON; - reads standard input)") -> None:
    """SCENE | --preset NAME, and --set: the same on run, study and submit."""
    parser.add_argument("scene", nargs="?", metavar="SCENE.json", help=what)
    parser.add_argument("--preset", metavar="NAME", help="a built-in scene instead of a file (see `runout presets`)")
    parser.add_argument("--set", action="append", type=parse_assignment, metavar="PATH=VALUE", help=SET_HELP)


_fail = fail  # the name the verbs used before this module existed
