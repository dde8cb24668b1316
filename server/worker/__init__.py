"""Queue side: the Celery app (Redis broker) and the embedded in-process worker (no broker)."""
