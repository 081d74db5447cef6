"""`runout serve`: uvicorn and the embedded local runner in one process, with one clean stop.

uvicorn handles SIGTERM and SIGINT itself (it stops accepting connections, finishes the
requests in flight, runs the app's shutdown) and then re-raises the signal it caught with
the handlers that were there before it started. Those are the StopSignals of the local
runner here, so the re-raised signal does not kill the process before the runner is
stopped: the first signal also tells the runner to begin stopping at once (its workers
checkpoint and hand back their jobs while uvicorn winds down), the process then waits for
the runner within RUNOUT_SHUTDOWN_GRACE_S, and returns 0 with no worker process left.
"""

from __future__ import annotations

import uvicorn
from fastapi import FastAPI

from worker.local_runner import LocalRunner, StopSignals, report_stop


class _Server(uvicorn.Server):
    """uvicorn that also starts the runner's stop when it receives a stop signal."""

    def __init__(self, config: uvicorn.Config, signals: StopSignals):
        super().__init__(config)
        self.stop_signals = signals

    def handle_exit(self, sig, frame) -> None:
        if self.stop_signals.runner is not None:
            self.stop_signals.runner.begin_stop()
        super().handle_exit(sig, frame)


def serve(app: FastAPI, *, host: str, port: int, log_level: str, grace_s: float,
          runner: LocalRunner | None = None) -> int:
    """Serve `app` until SIGTERM/SIGINT, then stop `runner` (already started) within
    `grace_s`; the exit status (1 if uvicorn could not start, else 0)."""
    signals = StopSignals(runner).install()
    server = _Server(uvicorn.Config(app, host=host, port=port, log_level=log_level,
                                    timeout_graceful_shutdown=max(1, int(grace_s))), signals)
    try:
        if not signals.received:  # a signal during start-up: do not start serving
            server.run()
    finally:
        if runner is not None:
            report_stop(runner.stop(grace_s))
    return 0 if server.started or signals.received else 1
