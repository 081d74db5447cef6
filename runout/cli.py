"""`runout`: the one command-line entry point (run, presets, study, serve, worker, submit, keys).

Local verbs (run, presets, study) live here; the service verbs are registered by
`runout.cli_service`. Bad input is one line (a refused scene: one line per field, naming
it) and exit status 2; see EPILOG for every exit status.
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


def _fail(message: str, code: int = EXIT_BAD_INPUT) -> None:
    print(f"runout: error: {message}", file=sys.stderr)
    raise SystemExit(code)


def describe_validation_error(error: ValidationError) -> str:
    """One line per refused field: `path: message`."""
    lines = []
    for e in error.errors(include_url=False):
        path = ".".join(str(p) for p in e["loc"]) or "(body)"
        lines.append(f"{path}: {e['msg']}")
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
                    _fail(f"--set {'.'.join(parts)}: {where} is a list of {len(node)}; "
                          f"{part!r} is not an index in it")
                index = int(part)
                if last:
                    node[index] = value
                else:
                    node = node[index]
            else:
                _fail(f"--set {'.'.join(parts)}: {where} is {json.dumps(node)}, not an object")


def read_scene_file(scene_file: str):
    """The JSON of a scene file (`-`: standard input); every way it can be unreadable is one line."""
    try:
        raw = sys.stdin.buffer.read() if scene_file == "-" else Path(scene_file).read_bytes()
    except FileNotFoundError:
        _fail(f"scene file not found: {scene_file}")
    except IsADirectoryError:
        _fail(f"{scene_file} is a directory, not a scene file")
    except OSError as exc:
        _fail(f"cannot read {scene_file}: {exc.strerror or exc}")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        _fail(f"{scene_file} is not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start}); "
              f"save it as UTF-8 JSON")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        _fail(f"{scene_file} is not valid JSON: {exc}")


def load_request(preset: str | None, scene_file: str | None, model=None, overrides=()):
    """The request from a preset name or a scene file (exactly the API's request body),
    with the `--set` overrides applied, validated as a whole."""
    from api_schemas import SimulationRequest, get_preset, preset_names

    model = model or SimulationRequest
    if (preset is None) == (scene_file is None):
        _fail("give exactly one of --preset NAME or SCENE.json")
    if preset is not None:
        if preset not in preset_names():
            _fail(f"unknown preset {preset!r}; choose one of: {', '.join(preset_names())}")
        request = get_preset(preset)
        if model is SimulationRequest and not overrides:
            return request
        data = request.as_json()
    else:
        data = read_scene_file(scene_file)
    if overrides:
        if not isinstance(data, dict):
            _fail(f"{scene_file}: the scene is {type(data).__name__}, not a JSON object; --set needs one")
        apply_overrides(data, overrides)
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        _fail(describe_validation_error(exc))


def prepare_out(out: str, create: bool = True) -> Path:
    """The output directory, created if missing; a file in the way is bad input."""
    path = Path(out)
    if path.exists() and not path.is_dir():
        _fail(f"--out {out}: exists and is not a directory")
    if create:
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            _fail(f"--out {out}: cannot create the directory: {exc.strerror or exc}")
    return path


def print_json(document) -> None:
    sys.stdout.write(json.dumps(document, indent=2) + "\n")
    sys.stdout.flush()


@contextlib.contextmanager
def working(args, request):
    """The progress callback for a local run or study (None with --quiet), closed at the end;
    with --json, anything printed meanwhile goes to stderr: stdout is the document alone."""
    from runout.cli_progress import make_progress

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


def check_limits(request) -> None:
    """The service's admission check (service.cost: steps, bytes stored, worker memory,
    with the RUNOUT_* limits of this environment); refuses with every broken limit."""
    from engine.timestep import TimeStepTooLarge
    from service import cost
    from service.settings import Settings

    settings = Settings()
    try:
        estimate = cost.estimate(request, settings)
    except TimeStepTooLarge as exc:
        _fail(f"{cost.dt_field(request)}: {exc}")
    except cost.RequestNotRunnable as exc:
        _fail(f"{exc.field}: {exc}")
    broken = cost.exceeded_limits(request, estimate, settings)
    if broken:
        _fail("the request exceeds the limits (raise the RUNOUT_* settings or pass --ignore-limits):\n  "
              + "\n  ".join(f"{b.field}: {b.message}" for b in broken))


def _settling_max(request) -> float | None:
    settling = getattr(getattr(request, "run", None), "settling", None)
    return getattr(settling, "max_time_s", None)


def cmd_run(args) -> int:
    from engine.errors import SimulationFailed
    from engine.timestep import TimeStepTooLarge
    from runout.cores import available_cores
    from runout.ensemble import run_parallel
    from runout.pipeline import planned_runs, run_request
    from runout.plan import RequestNotRunnable

    request = load_request(args.preset, args.scene, overrides=args.set or ())
    prepare_out(args.out, create=False)
    if not args.ignore_limits:
        check_limits(request)
    out = prepare_out(args.out)
    jobs = args.jobs if args.jobs is not None else available_cores()
    try:
        with working(args, request) as progress:
            if jobs > 1 and len(planned_runs(request)) > 1:
                summary = run_parallel(request, out, jobs, progress=progress)
            else:
                summary = run_request(request, out, progress=progress)
    except TimeStepTooLarge as exc:
        _fail(f"run.dt: {exc}")
    except RequestNotRunnable as exc:
        _fail(f"{exc.field}: {exc}")
    except SimulationFailed as exc:
        _fail(f"the run failed at t={exc.time_s:.4g} s: {exc.reason} ({exc.quantity})",
              EXIT_FAILED)
    if args.json:
        print_json(summary)
        return EXIT_OK
    for line in run_summary_lines(summary, request):
        print(line)
    print(f"wrote {out / 'result.json'}")
    return EXIT_OK


def run_summary_lines(summary: dict, request) -> list[str]:
    """The lines `runout run` prints for a result; for a seed preset's scene (decided by
    its scene block, api_schemas.presets.matching_preset) the seed paper's values are
    given beside ours, with where docs/validation.md explains the difference."""
    from api_schemas.presets import seed_case

    seed = seed_case(request)
    c = summary["column"]
    lines = [f"column: N={c['particle_count']}  M={c['total_mass_kg']:.4g} kg  H={c['height_m']:.4f} m  "
             f"a={c['aspect_ratio']:.3f}"]
    if seed is not None:
        lines.append(f"  seed paper ({seed.preset}): N={seed.particle_count}  M={seed.total_mass_kg:.4g} kg  "
                     f"H={seed.height_m:.3f} m  a={seed.aspect_ratio}")
    ro = summary["runout"]
    lines.append(f"run-out L(95% mass) = {ro['final_m']:.4f} m;  collapse stopped "
                 f"{'at rest' if ro.get('stop_reason') == 'at_rest' else 'at run.end_time_s'} at t = "
                 f"{_number(ro.get('stopped_at_s')):.3f} s")
    if seed is not None:
        lines.append(f"  seed paper: L = {seed.runout_m:.3f} m at t = {seed.runout_at_s:g} s "
                     f"{seed.pointer()}")
    if summary.get("peaks"):
        pk = summary["peaks"]
        lines.append(f"peak v_y = {_number(pk['vy']['value_m_s']):.3f} m/s at t={_number(pk['vy']['time_s']):.3f} s;  "
                     f"peak v_z = {_number(pk['vz']['value_m_s']):.3f} m/s at t={_number(pk['vz']['time_s']):.3f} s")
        if seed is not None:
            lines.append(f"  seed paper: {seed.peaks_line()}")
    cost = summary["cost"]
    lines.append(f"cost: {cost['wall_time_s']:.1f} s wall, {cost['particle_steps']:.3g} particle-steps, "
                 f"{_number(cost['particle_steps_per_s']):.3g} particle-steps/s")
    lines += [f"warning: {w}" for w in summary.get("warnings", [])]
    return lines


def _number(value) -> float:
    """A summary number for printing: null (not applicable) prints as nan."""
    return float("nan") if value is None else float(value)


def cmd_presets(args) -> int:
    from api_schemas import PRESET_DESCRIPTIONS, get_preset, preset_names

    if args.name is None:
        if args.json:
            print_json([{"name": n, "description": PRESET_DESCRIPTIONS.get(n, "")} for n in preset_names()])
            return EXIT_OK
        for name in preset_names():
            print(f"{name:18s} {PRESET_DESCRIPTIONS.get(name, '')}")
        return EXIT_OK
    if args.name not in preset_names():
        _fail(f"unknown preset {args.name!r}; choose one of: {', '.join(preset_names())}")
    print_json(get_preset(args.name).as_json())  # a scene file: JSON with or without --json
    return EXIT_OK


def cmd_study(args) -> int:
    from api_schemas import StudyRequest
    from runout.study import run_study_locally

    request = load_request(args.preset, args.scene, model=StudyRequest, overrides=args.set or ())
    out = prepare_out(args.out)
    with working(args, request) as progress:
        result = run_study_locally(request, out, progress=progress)
    if args.json:
        print_json(result)
        return EXIT_OK
    for row in result["levels"]:
        print(f"dt=t_c*{row['dt_fraction_of_tc']:<6g} wall={row['wall_time_s']:7.1f} s  "
              f"L={row['runout_m']:.4f} m  err={row.get('runout_error_m')}")
    print(f"wrote {out / 'study.json'} and {out / 'work_precision.png'}")
    return EXIT_OK


SET_HELP = ("change one field of the scene before it is validated, e.g. --set run.end_time_s=0.5 or "
            "--set 'run.seeds=[2,3]'; any dotted path of the request; VALUE is JSON if it parses, "
            "else a string; repeatable, applied in order")


def add_scene_arguments(parser: argparse.ArgumentParser, what: str = "scene file (the API's request body, "
                        "JSON; - reads standard input)") -> None:
    """SCENE | --preset NAME, and --set: the same on run, study and submit."""
    parser.add_argument("scene", nargs="?", metavar="SCENE.json", help=what)
    parser.add_argument("--preset", metavar="NAME", help="a built-in scene instead of a file (see `runout presets`)")
    parser.add_argument("--set", action="append", type=parse_assignment, metavar="PATH=VALUE", help=SET_HELP)


def package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("runout")
    except PackageNotFoundError:
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="runout", description=__doc__.splitlines()[0], epilog=EPILOG,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"%(prog)s {package_version()}",
                        help="print the installed version and exit")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name, help_text, description=None):
        return sub.add_parser(name, help=help_text, description=description or help_text, epilog=EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)

    run = command("run", "run one scene locally (no service) and write its files",
                  "Run one scene locally (no service): result.json, result.h5, plots/ (and paraview/) in --out.")
    add_scene_arguments(run)
    run.add_argument("--out", required=True, metavar="DIR", help="output directory (created if missing)")
    run.add_argument("--quiet", action="store_true", help="no progress on stderr")
    run.add_argument("--json", action="store_true",
                     help="print result.json on stdout and nothing else (the summary lines are left out)")
    run.add_argument("--jobs", type=positive_int, default=None, metavar="N",
                     help="run an ensemble's seeds and companion run in up to N processes at once "
                          "(default: the cores there are)")
    run.add_argument("--ignore-limits", action="store_true",
                     help="run even what the service would refuse (steps, stored bytes, worker memory)")
    run.set_defaults(func=cmd_run)

    presets = command("presets", "list the built-in scenes, or print one as a scene file")
    presets.add_argument("name", nargs="?", metavar="NAME",
                         help="print this preset as a scene file (JSON) instead of listing them")
    presets.add_argument("--json", action="store_true",
                         help="list as JSON ([{name, description}]); a named preset is JSON anyway")
    presets.set_defaults(func=cmd_presets)

    study = command("study", "error against run time: one scene on a ladder of time steps",
                    "Error against run time: one scene on a ladder of time steps (and seeds); "
                    "study.json and work_precision.png in --out.")
    add_scene_arguments(study, "study file (a scene plus optional levels/seeds, JSON; - reads standard input)")
    study.add_argument("--out", required=True, metavar="DIR", help="output directory (created if missing)")
    study.add_argument("--quiet", action="store_true", help="no progress on stderr")
    study.add_argument("--json", action="store_true", help="print study.json on stdout and nothing else")
    study.set_defaults(func=cmd_study)

    try:
        from runout.cli_service import add_service_commands
    except ImportError:  # the service extras are part of the package; this is defensive
        add_service_commands = None
    if add_service_commands is not None:
        add_service_commands(sub, command)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("runout: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    raise SystemExit(main())
