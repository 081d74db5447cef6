"""The embedded default: worker processes fed from the job store, no broker needed.

The store is the durable queue (queued rows survive any restart). A supervisor spawns N
worker processes (spawn start method: no state inherited from the API process), each
claiming the next queued job with a lease (the store's fair choice across tenants,
JobStore.claim_next: the tenant with the fewest running jobs, then the one served least
recently, and its oldest job) and running it with the one job driver;
the supervisor replaces a process that dies and runs the reconciler that re-queues jobs
whose lease expired (a worker killed mid-job), so no job stays `running` forever. A thread
of the supervisor delivers the webhooks of ended jobs (service.webhooks).

Shutdown (`stop`, or SIGTERM/SIGINT through `stop_on_signals`): workers claim nothing
more; a busy one checkpoints its job at the next output stop and hands it back to the
queue (worker.jobdriver), or publishes it if it ends first; one still busy when
RUNOUT_SHUTDOWN_GRACE_S is up is killed (its job is re-queued when its lease expires).
Worker processes ignore SIGINT (Ctrl-C reaches the whole process group; the supervisor
decides), treat their own SIGTERM like the supervisor's stop, and hand back their job
if the supervisor dies.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import threading
import time

from service import disk
from service.keys_cli import store_for
from service.settings import Settings

from . import process
from .process import warm_up, worker_id

log = logging.getLogger(__name__)

HAND_BACK_RESERVE_S = 3.0  # of the grace, kept for a worker to hand its job back and exit


def hand_back_s(grace_s: float) -> float:
    """How long a shutting-down worker waits for its job's checkpoint before handing it back."""
    return max(0.0, grace_s - min(HAND_BACK_RESERVE_S, grace_s / 4.0))


_terminated = False  # set by a worker process's SIGTERM handler


def _on_worker_sigterm(signum, frame) -> None:
    global _terminated
    _terminated = True


def worker_loop(settings_values: dict, stop) -> None:
    """Body of one worker process: claim, run, repeat until stopped (`stop.value` set by the
    supervisor), terminated or orphaned."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _on_worker_sigterm)
    from worker.jobdriver import run_claimed

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(processName)s %(levelname)s %(message)s")
    settings = Settings(**settings_values)
    store = store_for(settings)
    warm_up()
    me = worker_id()
    parent = multiprocessing.parent_process()

    def shutting_down() -> bool:
        return _terminated or bool(stop.value) or (parent is not None and not parent.is_alive())

    log.info("local worker %s ready", me)
    while not shutting_down():
        if disk.below_floor(settings.resolved_artifacts_dir, settings.min_free_disk_bytes) is not None:
            time.sleep(settings.poll_interval_s)  # a full results disk: the queued jobs wait, none fails on it
            continue
        job = store.claim_next(me, settings.lease_s, settings.max_attempts)
        if job is None:
            time.sleep(settings.poll_interval_s)
            continue
        log.info("job %s attempt %d started", job.id, job.attempt)
        state = run_claimed(store, job, settings.resolved_artifacts_dir, me, lease_s=settings.lease_s,
                            progress_interval_s=settings.progress_interval_s,
                            checkpoint_interval_s=settings.checkpoint_interval_s,
                            shutdown=shutting_down, hand_back_s=hand_back_s(settings.shutdown_grace_s))
        log.info("job %s attempt %d ended %s", job.id, job.attempt, state)
        if process.recycle_requested():  # the supervisor starts a fresh process in its place
            break
    store.close()
    log.info("local worker %s stopped", me)
    if process.recycle_requested():
        # No interpreter teardown: HDF5's finalisers in a process whose write failed crash (SIGSEGV).
        logging.shutdown()
        os._exit(0)


def reconcile_once(store, settings: Settings, me: str) -> None:
    """Re-queue expired leases; assemble studies whose jobs have all ended (the worker
    that ended the last one normally does it; this covers one that died meanwhile); remove
    ended jobs past RUNOUT_RETENTION_DAYS with their files (service.retention)."""
    from worker.jobdriver import execute_job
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
        self.concurrency = concurrency or settings.resolved_worker_concurrency
        self._context = multiprocessing.get_context("spawn")
        # A byte of shared memory, not an Event: reading it takes no lock, so a worker killed
        # or stopped at any moment cannot leave the supervisor blocked on it, and it needs no
        # named semaphore (nothing for the resource tracker to report as leaked).
        self._stop = self._context.RawValue("b", 0)
        self._halt = threading.Event()
        self.processes: list[multiprocessing.Process] = []
        self._thread: threading.Thread | None = None
        self._supervisor_id = worker_id()
        self._stop_began: float | None = None
        self._forced = False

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
        from service.webhooks import start_delivery_thread

        self._webhooks = start_delivery_thread(self.settings, self._halt)
        return self

    def _supervise(self) -> None:
        store = store_for(self.settings)
        next_reconcile = 0.0
        while not self._halt.wait(0.2):
            for i, process in enumerate(self.processes):
                if not self._stop.value and not process.is_alive():
                    log.warning("worker process %s exited (%s); replacing it", process.pid, process.exitcode)
                    self.processes[i] = self._spawn(i)
            if time.monotonic() >= next_reconcile:
                next_reconcile = time.monotonic() + self.settings.reconcile_interval_s
                try:
                    reconcile_once(store, self.settings, self._supervisor_id)
                except Exception:
                    log.exception("reconciler pass failed")
        store.close()

    def begin_stop(self) -> None:
        """Claim nothing more; busy workers begin to checkpoint and hand back (returns at once)."""
        if self._stop_began is None:
            self._stop_began = time.monotonic()
        self._stop.value = 1

    def force(self) -> None:
        """Cut the grace short: the workers still busy are killed now (a second signal)."""
        self._forced = True

    def stop(self, grace_s: float | None = None) -> dict:
        """Stop the workers within `grace_s` (default RUNOUT_SHUTDOWN_GRACE_S) of begin_stop:
        each ends or hands back its job and exits; one still alive then is killed (its job
        is re-queued when its lease expires). Returns what happened, for the log."""
        grace = self.settings.shutdown_grace_s if grace_s is None else grace_s
        self.begin_stop()
        deadline = self._stop_began + grace
        self._halt.set()
        if self._thread is not None:
            self._thread.join(max(0.0, deadline - time.monotonic()))
        while any(p.is_alive() for p in self.processes) and time.monotonic() < deadline and not self._forced:
            time.sleep(0.05)
        killed = [p.pid for p in self.processes if p.is_alive()]
        for process in self.processes:
            if process.is_alive():
                log.warning("worker process %s still busy after the %.1f s grace; killing it "
                            "(its job is re-queued when its lease expires)", process.pid, grace)
                process.kill()
            process.join(5.0)
        for process in self.processes:
            if process.exitcode is not None:
                process.close()
        self.processes = []
        return {"stopped_in_s": round(time.monotonic() - self._stop_began, 2), "killed": killed}


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopSignals:
    """SIGTERM and SIGINT handlers of a process that supervises a LocalRunner: the first
    signal begins the runner's stop, a later one cuts its grace short (`force`)."""

    def __init__(self, runner: LocalRunner | None = None):
        self.runner = runner
        self.received: list[int] = []

    def install(self) -> "StopSignals":
        for sig in STOP_SIGNALS:
            signal.signal(sig, self.handle)
        return self

    def handle(self, signum, frame=None) -> None:
        self.received.append(signum)
        if self.runner is not None:
            self.runner.begin_stop() if len(self.received) == 1 else self.runner.force()


def report_stop(report: dict) -> None:
    """One line on the terminal and in the log: how the stop went."""
    print(f"local runner stopped in {report['stopped_in_s']} s"
          + (f"; killed busy worker(s) {report['killed']}" if report["killed"] else ""), flush=True)


def run_forever(settings: Settings, concurrency: int | None = None) -> None:
    """`runout worker` without a broker: supervise until SIGTERM or SIGINT, then stop cleanly."""
    runner = LocalRunner(settings, concurrency)
    signals = StopSignals(runner).install()
    runner.start()
    while not signals.received:
        time.sleep(0.2)
    report_stop(runner.stop())
