"""`runout`: the one command-line entry point (run, presets, study, serve, worker, submit, keys).

Local verbs (run, presets, study) live here; the service verbs are registered by
`runout.cli_service`. Bad input is one clear message naming the field, exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from pydantic import ValidationError

EXIT_BAD_INPUT = 2


def _fail(message: str) -> None:
    print(f"runout: error: {message}", file=sys.stderr)
    raise SystemExit(EXIT_BAD_INPUT)


def describe_validation_error(error: ValidationError) -> str:
    """One line per refused field: `path: message`."""
    lines = []
    for e in error.errors(include_url=False):
        path = ".".join(str(p) for p in e["loc"]) or "(body)"
        lines.append(f"{path}: {e['msg']}")
    return "invalid scene:\n  " + "\n  ".join(lines)


def load_request(preset: str | None, scene_file: str | None, model=None):
    """The request from a preset name or a scene file (exactly the API's request body)."""
    from api_schemas import SimulationRequest, get_preset, preset_names

    model = model or SimulationRequest
    if (preset is None) == (scene_file is None):
        _fail("give exactly one of --preset NAME or SCENE.json")
    if preset is not None:
        if preset not in preset_names():
            _fail(f"unknown preset {preset!r}; choose one of: {', '.join(preset_names())}")
        request = get_preset(preset)
        return request if model is SimulationRequest else model.model_validate(request.as_json())
    try:
        data = json.loads(Path(scene_file).read_text())
    except FileNotFoundError:
        _fail(f"scene file not found: {scene_file}")
    except json.JSONDecodeError as exc:
        _fail(f"{scene_file} is not valid JSON: {exc}")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        _fail(describe_validation_error(exc))


class TerminalProgress:
    """Simulated time, particle-steps per second and ETA on one refreshing line."""

    def __init__(self, stream=sys.stderr, min_interval_s: float = 0.5):
        self.stream = stream
        self.min_interval_s = min_interval_s
        self._last = 0.0

    def __call__(self, p) -> None:
        now = time.monotonic()
        if now - self._last < self.min_interval_s and p.fraction < 1.0:
            return
        self._last = now
        eta = f"{p.eta_s:6.1f} s" if p.eta_s is not None else "   ?  "
        rate = p.steps / p.wall_time_s if p.wall_time_s > 0 else 0.0
        self.stream.write(f"\r{p.phase:9s} t={p.simulated_time_s:7.3f}/{p.end_time_s:g} s  "
                          f"{100 * p.fraction:5.1f}%  {rate:9.0f} steps/s  ETA {eta}")
        if p.fraction >= 1.0:
            self.stream.write("\n")
        self.stream.flush()


def positive_int(text: str) -> int:
    value = int(text)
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


def cmd_run(args) -> int:
    from engine.timestep import TimeStepTooLarge
    from runout.ensemble import default_jobs, run_parallel
    from runout.pipeline import planned_runs, run_request
    from runout.plan import RequestNotRunnable

    request = load_request(args.preset, args.scene)
    if not args.ignore_limits:
        check_limits(request)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = args.jobs if args.jobs is not None else default_jobs()
    progress = None if args.quiet else TerminalProgress()
    try:
        if jobs > 1 and len(planned_runs(request)) > 1:
            summary = run_parallel(request, out, jobs, progress=progress)
        else:
            summary = run_request(request, out, progress=progress)
    except TimeStepTooLarge as exc:
        _fail(f"run.dt: {exc}")
    except RequestNotRunnable as exc:
        _fail(f"{exc.field}: {exc}")
    c = summary["column"]
    print(f"column: N={c['particle_count']}  M={c['total_mass_kg']:.4g} kg  H={c['height_m']:.4f} m  "
          f"a={c['aspect_ratio']:.3f}")
    ro = summary["runout"]
    print(f"run-out L(95% mass) = {ro['final_m']:.4f} m;  collapse stopped "
          f"{'at rest' if ro.get('stop_reason') == 'at_rest' else 'at run.end_time_s'} at t = "
          f"{ro.get('stopped_at_s', float('nan')):.3f} s")
    if "peaks" in summary:
        pk = summary["peaks"]
        print(f"peak v_y = {pk['vy']['value_m_s']:.3f} m/s at t={pk['vy']['time_s']:.3f} s;  "
              f"peak v_z = {pk['vz']['value_m_s']:.3f} m/s at t={pk['vz']['time_s']:.3f} s")
    cost = summary["cost"]
    print(f"cost: {cost['wall_time_s']:.1f} s wall, {cost['particle_steps']:.3g} particle-steps, "
          f"{cost['particle_steps_per_s']:.3g} particle-steps/s")
    for w in summary.get("warnings", []):
        print(f"warning: {w}")
    print(f"wrote {out / 'result.json'}")
    return 0


def cmd_presets(args) -> int:
    from api_schemas import PRESET_DESCRIPTIONS, get_preset, preset_names

    if args.name is None:
        for name in preset_names():
            print(f"{name:18s} {PRESET_DESCRIPTIONS.get(name, '')}")
        return 0
    if args.name not in preset_names():
        _fail(f"unknown preset {args.name!r}; choose one of: {', '.join(preset_names())}")
    print(json.dumps(get_preset(args.name).as_json(), indent=2))
    return 0


def cmd_study(args) -> int:
    from api_schemas import StudyRequest
    from runout.study import run_study_locally

    request = load_request(args.preset, args.scene, model=StudyRequest)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    result = run_study_locally(request, out, progress=None if args.quiet else TerminalProgress())
    for row in result["levels"]:
        print(f"dt=t_c*{row['dt_fraction_of_tc']:<6g} wall={row['wall_time_s']:7.1f} s  "
              f"L={row['runout_m']:.4f} m  err={row.get('runout_error_m')}")
    print(f"wrote {out / 'study.json'} and {out / 'work_precision.png'}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="runout", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="run one scene locally (no service) and write its files")
    run.add_argument("scene", nargs="?", help="scene file (the API's request body, JSON)")
    run.add_argument("--preset", help="a built-in scene (see `runout presets`)")
    run.add_argument("--out", required=True, help="output directory")
    run.add_argument("--quiet", action="store_true", help="no progress line")
    run.add_argument("--jobs", type=positive_int, default=None, metavar="N",
                     help="run an ensemble's seeds and companion run in up to N processes at once "
                          "(default: the cores there are)")
    run.add_argument("--ignore-limits", action="store_true",
                     help="run even what the service would refuse (steps, stored bytes, worker memory)")
    run.set_defaults(func=cmd_run)

    presets = sub.add_parser("presets", help="list the built-in scenes, or print one as a scene file")
    presets.add_argument("name", nargs="?")
    presets.set_defaults(func=cmd_presets)

    study = sub.add_parser("study", help="error against run time: one scene on a ladder of time steps")
    study.add_argument("scene", nargs="?", help="study file (a scene plus optional levels/seeds)")
    study.add_argument("--preset", help="a built-in scene")
    study.add_argument("--out", required=True, help="output directory")
    study.add_argument("--quiet", action="store_true")
    study.set_defaults(func=cmd_study)

    try:
        from runout.cli_service import add_service_commands
    except ImportError:  # the service extras are part of the package; this is defensive
        add_service_commands = None
    if add_service_commands is not None:
        add_service_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
