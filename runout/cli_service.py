"""The service verbs of `runout`: serve, worker, submit, keys (registered by runout.cli).

`runout serve` is the embedded default: the API plus local worker processes over one
SQLite job store, no Redis, no Docker; setting RUNOUT_BROKER_URL switches the queue to
Celery, and `runout worker` adds capacity on any machine that sees the store.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

DEFAULT_URL = "http://127.0.0.1:8000"


def _settings():
    from service.settings import Settings

    return Settings()


def cmd_serve(args) -> int:
    from service.app import create_app
    from service.keys_cli import ensure_local_key

    settings = _settings()
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    key, created = ensure_local_key(settings)
    url = f"http://{args.host}:{args.port}"
    if created:  # shown once; afterwards only where it is, so that logs do not collect it
        print(f"created a local API key for tenant 'local' in {settings.local_key_path}")
        print(f"API key: {key}")
        print(f"try: curl -H 'Authorization: Bearer {key}' {url}/v1/presets")
    else:
        print(f"local API key (tenant 'local'): in {settings.local_key_path}")
        print(f"try: curl -H \"Authorization: Bearer $(cat {settings.local_key_path})\" {url}/v1/presets")
    runner = None
    if settings.embedded and not args.no_worker:
        from worker.local_runner import LocalRunner

        runner = LocalRunner(settings).start()
        print(f"local runner: {runner.concurrency} worker process(es) over {settings.resolved_store_url}")
    elif not settings.embedded:
        print(f"jobs go to Celery at {settings.broker_url} (queue {settings.queue_name}); start `runout worker`")
    sys.stdout.flush()
    from service.serve import serve  # SIGTERM/SIGINT: stop serving, then stop the runner within the grace

    return serve(create_app(settings), host=args.host, port=args.port, log_level=args.log_level,
                 grace_s=settings.shutdown_grace_s, runner=runner)


def cmd_worker(args) -> int:
    settings = _settings()
    concurrency = args.concurrency or settings.resolved_worker_concurrency
    if settings.embedded:
        from worker.local_runner import run_forever

        print(f"local runner: {concurrency} worker process(es) over {settings.resolved_store_url}", flush=True)
        run_forever(settings, concurrency)
        return 0
    from worker.celery_app import app

    app.worker_main(["worker", f"--loglevel={args.log_level.upper()}", "-Q", settings.queue_name,
                     f"--concurrency={concurrency}", f"--hostname=runout-{os.getpid()}@%h"])
    return 0


def _client(args):
    from runout.client import RunoutClient

    key = args.api_key or os.environ.get("RUNOUT_API_KEY")
    if key is None:
        path = _settings().local_key_path
        key = path.read_text().strip() if path.is_file() else None
    return RunoutClient(args.url, key)


def cmd_submit(args) -> int:
    from runout.cli import load_request
    from runout.client import RunoutError

    request = load_request(args.preset, args.scene)
    with _client(args) as client:
        try:
            job = client.submit(request, idempotency_key=args.idempotency_key)
            print(f"submitted {job['id']} ({job['state']})", flush=True)
            if not args.wait:
                print(job["id"])
                return 0
            job = client.wait(job["id"], on_progress=_print_progress)
            print(file=sys.stderr)
            if job["state"] != "succeeded":
                print(f"job {job['id']} {job['state']}: {json.dumps(job.get('error'))}", file=sys.stderr)
                return 1
            if args.out:
                out = Path(args.out)
                out.mkdir(parents=True, exist_ok=True)
                (out / "result.json").write_text(json.dumps(client.result(job["id"]), indent=2))
                client.download_h5(job["id"], out / "result.h5")
                for name in job["links"].get("plots", {}):
                    client.download_plot(job["id"], name, out / "plots" / f"{name}.png")
                print(f"wrote {out}")
            print(job["id"])
            return 0
        except RunoutError as exc:
            print(f"runout: error: {exc}", file=sys.stderr)
            return 2 if exc.status in (400, 404, 413, 422) else 1


def _print_progress(job: dict) -> None:
    p = job["progress"]
    eta = f"{p['eta_s']:.0f} s" if p.get("eta_s") is not None else "?"
    sys.stderr.write(f"\r{job['state']:9s} {100 * p['fraction']:5.1f}%  ETA {eta}   ")
    sys.stderr.flush()


def cmd_keys(args) -> int:
    from service import keys_cli

    settings = _settings()
    if args.keys_command == "create":
        try:
            key = keys_cli.create_key(settings, args.tenant)
        except ValueError as exc:
            print(f"runout: error: {exc}", file=sys.stderr)
            return 2
        print(f"created a key for tenant {args.tenant!r}; it is shown only once:")
        print(key)
        return 0
    if args.keys_command == "revoke":
        if keys_cli.revoke_key(settings, args.key):
            print("revoked")
            return 0
        print("runout: error: no active key matches", file=sys.stderr)
        return 1
    for k in keys_cli.list_keys(settings, args.tenant):
        print(f"{k.id}  {k.tenant:20s} {'revoked' if k.revoked_at else 'active'}")
    return 0


def add_service_commands(subparsers) -> None:
    """Register serve, worker, submit and keys on runout's sub-command parser."""
    serve = subparsers.add_parser("serve", help="start the API (and local workers) on this machine")
    serve.add_argument("--host", default="127.0.0.1")
    serve.add_argument("--port", type=int, default=8000)
    serve.add_argument("--no-worker", action="store_true", help="API only; workers run elsewhere")
    serve.add_argument("--log-level", default="info")
    serve.set_defaults(func=cmd_serve)

    worker = subparsers.add_parser("worker", help="start a worker (Celery if a broker is set, else local)")
    worker.add_argument("--concurrency", type=int, default=None, help="processes (default RUNOUT_WORKER_CONCURRENCY)")
    worker.add_argument("--log-level", default="info")
    worker.set_defaults(func=cmd_worker)

    submit = subparsers.add_parser("submit", help="submit a scene to a running service")
    submit.add_argument("scene", nargs="?", help="scene file (the API's request body, JSON)")
    submit.add_argument("--preset", help="a built-in scene")
    submit.add_argument("--wait", action="store_true", help="wait for the end, showing progress")
    submit.add_argument("--out", help="with --wait: download result.json, result.h5 and plots here")
    submit.add_argument("--url", default=os.environ.get("RUNOUT_URL", DEFAULT_URL))
    submit.add_argument("--api-key", help="default: $RUNOUT_API_KEY, else the local key file")
    submit.add_argument("--idempotency-key", help="repeat a submission safely")
    submit.set_defaults(func=cmd_submit)

    keys = subparsers.add_parser("keys", help="manage API keys")
    keys_sub = keys.add_subparsers(dest="keys_command", required=True)
    create = keys_sub.add_parser("create", help="create a key for TENANT (printed alone on the last line)")
    create.add_argument("tenant")
    revoke = keys_sub.add_parser("revoke", help="revoke a key, given whole or by its id")
    revoke.add_argument("key", metavar="KEY_OR_ID")
    listing = keys_sub.add_parser("list", help="list keys (ids and tenants, never the keys)")
    listing.add_argument("--tenant")
    keys.set_defaults(func=cmd_keys)


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry (`python -m runout.cli_service`), same verbs as `runout`."""
    parser = argparse.ArgumentParser(prog="runout")
    add_service_commands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
