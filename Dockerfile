# posetrack-bench: one image for the API and the Celery worker (see docker-compose.yml).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    POSETRACK_DATA_DIR=/data \
    POSETRACK_MIGRATIONS_DIR=/app/migrations

WORKDIR /app
COPY pyproject.toml README.md ./
COPY evaluator ./evaluator
COPY server ./server
COPY baselines ./baselines
COPY migrations ./migrations
RUN pip install --no-cache-dir . \
    && useradd --create-home --uid 1000 posetrack \
    && mkdir -p /data && chown posetrack /data
USER posetrack
VOLUME ["/data"]
EXPOSE 8000
CMD ["posetrack-server", "serve", "--host", "0.0.0.0", "--port", "8000"]
