# Production shape: API + Celery worker on PostgreSQL and Redis. The API and the worker share
# the data volume (uploads and GT files); the database holds everything else.
#   docker compose up -d
#   docker compose exec api posetrack-server create-user admin --team hosts --admin
#   docker compose exec api posetrack-server load-gt --challenge C --task pose-tracking --split test /data/incoming/gt
x-posetrack-env: &posetrack-env
  POSETRACK_DATABASE_URL: postgresql+psycopg://posetrack:posetrack@postgres:5432/posetrack
  POSETRACK_BROKER_URL: redis://redis:6379/0
  POSETRACK_DATA_DIR: /data
  # Each API process takes uploads (store, unpack, validate, commit) in 1 spawned intake process
  # at a lower CPU priority, so that its reads never wait behind an upload; rendered boards are
  # shared through Redis (the broker's) and precomputed by the worker that finished an
  # evaluation. The figures in docs/reliability.md ("Load") were measured with this shape
  # (on loopback, not in Docker: no Docker engine was available). Workers ignore these.
  POSETRACK_INTAKE_PROCESSES: "1"
  POSETRACK_INTAKE_NICE: "10"
  POSETRACK_LEADERBOARD_CACHE_SECONDS: "0.5"
  POSETRACK_LEADERBOARD_STALE_SECONDS: "2"

services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: posetrack
      POSTGRES_PASSWORD: posetrack
      POSTGRES_DB: posetrack
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U posetrack"]
      interval: 5s
      retries: 10

  redis:
    image: redis:7
    # Queue messages survive a Redis restart (append-only file).
    command: ["redis-server", "--appendonly", "yes"]
    volumes:
      - redisdata:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      retries: 10

  api:
    build: .
    environment: *posetrack-env
    # 2 serving processes (uvicorn workers on one socket) share the leaderboards through
    # PostgreSQL's versions and the Redis board store; a finished evaluation is on both within
    # POSETRACK_LEADERBOARD_STALE_SECONDS.
    command: ["sh", "-c", "posetrack-server migrate && posetrack-server serve --host 0.0.0.0 --port 8000 --processes 2"]
    ports:
      - "8000:8000"
    volumes:
      - posetrack-data:/data
    depends_on:
      postgres: {condition: service_healthy}
      redis: {condition: service_healthy}
    restart: unless-stopped

  worker:
    build: .
    environment: *posetrack-env
    # Exactly one worker runs the periodic sweep (--beat); scale others with --no-beat.
    command: ["posetrack-server", "worker", "--concurrency", "2", "--beat"]
    volumes:
      - posetrack-data:/data
    depends_on:
      api: {condition: service_started}
    restart: unless-stopped

volumes:
  pgdata:
  redisdata:
  posetrack-data:
