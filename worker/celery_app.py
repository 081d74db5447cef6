"""The Celery app: a task that carries only a job id and runs it with the one job driver.

Settings that lose no work: late acknowledgement (a message is acked only when the task
returns), re-queue when the pool process dies, prefetch of one (a busy worker does not
sit on queued jobs), per-job soft/hard time limits from the cost estimate (set by the
dispatcher), and a Redis visibility timeout longer than the longest hard limit (else
Redis would redeliver a long job while it still runs). No result backend: the job store
is the truth. Each worker node also runs a reconciler that re-queues (and re-sends) jobs
whose lease expired, which covers a pool process killed mid-job, and removes ended jobs
past RUNOUT_RETENTION_DAYS with their files (service.retention), and a thread beside it
delivers the webhooks of ended jobs (service.webhooks; deliveries are claimed in the store,
so several worker nodes never post the same attempt twice).
"""

from __future__ import annotations

import logging
import os
import threading
import time

from celery import Celery, signals

from service.keys_cli import store_for
from service.retention import sweep
from service.settings import Settings, get_settings

from .process import warm_up, worker_id

log = logging.getLogger(__name__)

TASK_NAME = "runout.run_job"


def make_celery(settings: Settings) -> Celery:
    app = Celery("runout", broker=settings.broker_url, set_as_current=False)
    app.conf.update(
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        worker_prefetch_multiplier=1,
        task_ignore_result=True,
        result_backend=None,
        task_default_queue=settings.queue_name,
        task_routes={TASK_NAME: {"queue": settings.queue_name}},
        broker_transport_options={"visibility_timeout": settings.visibility_timeout_s},
        broker_connection_retry_on_startup=True,
        worker_proc_alive_timeout=300.0,
        worker_hijack_root_logger=False,
        worker_concurrency=settings.resolved_worker_concurrency,
    )
    process_state: dict = {}

    def job_store():
        # One store (connections) per pool process, opened after the fork.
        if process_state.get("pid") != os.getpid():
            process_state.update(pid=os.getpid(), store=store_for(settings), worker_id=worker_id())
        return process_state["store"], process_state["worker_id"]

    @app.task(name=TASK_NAME, acks_late=True, reject_on_worker_lost=True, ignore_result=True)
    def run_job(job_id: str) -> None:
        from worker.jobdriver import execute_job

        store, wid = job_store()
        execute_job(store, job_id, settings.resolved_artifacts_dir, wid, lease_s=settings.lease_s,
                    max_attempts=settings.max_attempts, progress_interval_s=settings.progress_interval_s,
                    checkpoint_interval_s=settings.checkpoint_interval_s,
                    dispatch=lambda job: send(app, store, job))  # a calibration's next round

    app.runout_settings = settings
    return app


def dispatch(app: Celery, job_id: str, cost: dict | None) -> None:
    """Send a job to the workers with the time limits of its cost estimate."""
    limits = {}
    if cost:
        limits = {"soft_time_limit": cost["soft_time_limit_s"], "time_limit": cost["hard_time_limit_s"]}
    app.send_task(TASK_NAME, args=[job_id], queue=app.runout_settings.queue_name, **limits)


def send(app: Celery, store, job) -> None:
    """dispatch, then the job marked as sent (a sender that dies between the two leaves it
    unmarked, and the reconciler sends it again: a second message for a job is harmless, its
    claim is taken once)."""
    dispatch(app, job.id, None if job.kind != "simulation" else job.cost)  # a parent has no time limits
    store.mark_sent([job.id])


def reconcile_forever(app: Celery, stop: threading.Event) -> None:
    """Re-queue expired leases and re-send their messages; send the queued jobs whose sender
    died between storing and sending them (RUNOUT_RESEND_UNSENT_AFTER_S); until `stop` is set."""
    settings: Settings = app.runout_settings
    store = store_for(settings)
    while not stop.wait(settings.reconcile_interval_s):
        try:
            report = store.reconcile(settings.max_attempts)
            for job_id in report.requeued:
                job = store.get_job(job_id)
                log.warning("job %s lost its worker; re-sent (attempt %d so far)", job_id, job.attempt)
                send(app, store, job)
            for job in store.unsent_jobs(time.time() - settings.resend_unsent_after_s):
                log.warning("job %s was stored but never sent (its sender stopped in between); sent now", job.id)
                send(app, store, job)
            for study_id in store.ready_studies():  # its last job's worker died before assembling it
                dispatch(app, study_id, None)
            sweep(store, settings)  # ended jobs past RUNOUT_RETENTION_DAYS, with their files
        except Exception:
            log.exception("reconciler pass failed")
    store.close()


app = make_celery(get_settings())
_stop_reconciler = threading.Event()


@signals.worker_init.connect
def _warm_up_before_fork(**_):
    """Warm up in the main process so that every forked pool process inherits the code."""
    warm_up()


@signals.worker_ready.connect
def _start_reconciler(sender=None, **_):
    threading.Thread(target=reconcile_forever, args=(app, _stop_reconciler), name="reconciler",
                     daemon=True).start()
    from service.webhooks import start_delivery_thread

    start_delivery_thread(app.runout_settings, _stop_reconciler)


@signals.worker_shutdown.connect
def _stop(**_):
    _stop_reconciler.set()
