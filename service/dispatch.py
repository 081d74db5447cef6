"""How a stored job reaches a worker: nothing to do embedded, a Celery message otherwise.

Embedded, the job store is the durable queue and the local runner polls it; with a
broker, the message carries only the job id and the store keeps everything else.
"""

from __future__ import annotations

from .settings import Settings
from .store import Job


class EmbeddedDispatcher:
    """The local runner claims queued jobs from the store by itself."""

    name = "embedded"

    def dispatch(self, job: Job) -> None:
        return None

    def ping(self) -> None:
        return None


class CeleryDispatcher:
    """Sends `runout.run_job(job_id)` with the job's time limits."""

    name = "celery"

    def __init__(self, settings: Settings):
        from worker.celery_app import make_celery

        self.app = make_celery(settings)

    def dispatch(self, job: Job) -> None:
        from worker.celery_app import dispatch

        dispatch(self.app, job.id, job.cost)

    def ping(self) -> None:
        with self.app.connection_for_write() as connection:
            connection.ensure_connection(max_retries=1, timeout=2)


def dispatcher_for(settings: Settings) -> EmbeddedDispatcher | CeleryDispatcher:
    return EmbeddedDispatcher() if settings.embedded else CeleryDispatcher(settings)
