"""The embedded default: worker processes fed from the job store, no broker needed.

The store is the durable queue (queued rows survive any restart). A supervisor spawns N
worker processes (spawn start method: no state inherited from the API process), each
claiming the oldest queued job with a lease and running it with the one job driver;
the supervisor replaces a process that dies and runs the reconciler that re-queues jobs
whose lease expired (a worker killed mid-job), so no job stays `running` forever.
"""

from __future__ import annotations

import logging
import multiprocessing
import signal
import threading
import time

from service.keys_cli import store_for
from service.settings import Settings

from .process import warm_up, worker_id

log = logging.getLogger(__name__)


def worker_loop(settings_values: dict, stop: "multiprocessing.synchronize.Event") -> None:
    """Body of one worker process: claim, run, repeat until stopped or orphaned."""
    from runout.jobdriver import run_claimed

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(processName)s %(levelname)s %(message)s")
    settings = Settings(**settings_values)
    store = store_for(settings)
    warm_up()
    me = worker_id()
    parent = multiprocessing.parent_process()
    log.info("local worker %s ready", me)
    while not stop.is_set() and (parent is None or parent.is_alive()):
        job = store.claim_next(me, settings.lease_s, settings.max_attempts)
        if job is None:
            stop.wait(settings.poll_interval_s)
            continue
        log.info("job %s attempt %d started", job.id, job.attempt)
        state = run_claimed(store, job, settings.resolved_artifacts_dir, me, lease_s=settings.lease_s,
                            progress_interval_s=settings.progress_interval_s,
                            checkpoint_interval_s=settings.checkpoint_interval_s)
        log.info("job %s attempt %d ended %s", job.id, job.attempt, state)
    store.close()


def reconcile_once(store, settings: Settings, me: str) -> None:
    """Re-queue expired leases; assemble studies whose jobs have all ended (the worker
    that ended the last one normally does it; this covers one that died meanwhile); remove
    ended jobs past RUNOUT_RETENTION_DAYS with their files (service.retention)."""
    from runout.jobdriver import execute_job
    from service.retention import sweep

    report = store.reconcile(settings.max_attempts)
    if report.requeued or report.failed:
        log.warning("reconciler: re-queued %s, failed %s", report.requeued, report.failed)
    for study_id in store.ready_studies():
        execute_job(store, study_id, settings.resolved_artifacts_dir, me, lease_s=settings.lease_s,
                    max_attempts=settings.max_attempts)
    sweep(store, settings)


class LocalRunner:
    """Supervisor of `concurrency` worker processes plus the reconciler."""

    def __init__(self, settings: Settings, concurrency: int | None = None):
        self.settings = settings
        self.concurrency = concurrency or settings.worker_concurrency
        self._context = multiprocessing.get_context("spawn")
        self._stop = self._context.Event()
        self._halt = threading.Event()
        self.processes: list[multiprocessing.Process] = []
        self._thread: threading.Thread | None = None
        self._supervisor_id = worker_id()

    def _spawn(self, index: int) -> multiprocessing.Process:
        values = self.settings.model_dump(exclude_unset=False)
        process = self._context.Process(target=worker_loop, args=(values, self._stop),
                                        name=f"runout-worker-{index}", daemon=True)
        process.start()
        return process

    def start(self) -> "LocalRunner":
        self.processes = [self._spawn(i) for i in range(self.concurrency)]
        self._thread = threading.Thread(target=self._supervise, name="local-runner", daemon=True)
        self._thread.start()
        return self

    def _supervise(self) -> None:
        store = store_for(self.settings)
        next_reconcile = 0.0
        while not self._halt.wait(0.2):
            for i, process in enumerate(self.processes):
                if not process.is_alive() and not self._stop.is_set():
                    log.warning("worker process %s exited (%s); replacing it", process.pid, process.exitcode)
                    self.processes[i] = self._spawn(i)
            if time.monotonic() >= next_reconcile:
                next_reconcile = time.monotonic() + self.settings.reconcile_interval_s
                try:
                    reconcile_once(store, self.settings, self._supervisor_id)
                except Exception:
                    log.exception("reconciler pass failed")
        store.close()

    def stop(self, grace_s: float = 5.0) -> None:
        """Ask workers to stop after their current job; terminate those still busy after
        `grace_s` (their jobs are re-queued when the lease expires)."""
        self._stop.set()
        self._halt.set()
        if self._thread is not None:
            self._thread.join()
        deadline = time.monotonic() + grace_s
        for process in self.processes:
            process.join(max(0.0, deadline - time.monotonic()))
            if process.is_alive():
                process.terminate()
                process.join(5.0)


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def run_forever(settings: Settings, concurrency: int | None = None) -> None:
    """`runout worker` without a broker: supervise until interrupted."""
    signal.signal(signal.SIGTERM, _interrupt)
    runner = LocalRunner(settings, concurrency).start()
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        runner.stop()
