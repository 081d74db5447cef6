"""Workers that run stored jobs: Celery on Redis for scale-out, the local runner embedded."""
