# Scale-out deployment: Redis (append-only) as the broker, PostgreSQL as the job store,
# one API container and N workers sharing the artifacts volume.
#   docker compose up --build --scale worker=4
#   docker compose run --rm api runout keys create my-team
x-runout-env: &runout-env
  RUNOUT_BROKER_URL: redis://redis:6379/0
  RUNOUT_STORE_URL: postgresql://runout:runout@postgres:5432/runout
  RUNOUT_DATA_DIR: /data
  RUNOUT_ARTIFACTS_DIR: /artifacts
  RUNOUT_QUEUE_NAME: runout
  RUNOUT_LEASE_S: "30"
  RUNOUT_MAX_ATTEMPTS: "3"
  RUNOUT_WORKER_CONCURRENCY: "2"
  RUNOUT_MAX_ACTIVE_JOBS_PER_TENANT: "20"

services:
  redis:
    image: redis:7
    # appendonly + fsync every second: an acknowledged submission survives a Redis restart
    # (at most the last second of messages can be lost on a power cut; the job store still
    # has those jobs queued).
    command: ["redis-server", "--appendonly", "yes", "--appendfsync", "everysec"]
    volumes:
      - redis-data:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      retries: 10

  postgres:
    image: postgres:16
    environment:
      POSTGRES_USER: runout
      POSTGRES_PASSWORD: runout
      POSTGRES_DB: runout
    volumes:
      - postgres-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "runout"]
      interval: 5s
      retries: 10

  api:
    build: .
    command: ["runout", "serve", "--host", "0.0.0.0", "--port", "8000", "--no-worker"]
    environment: *runout-env
    ports:
      - "8000:8000"
    volumes:
      - artifacts:/artifacts
      - api-data:/data
    depends_on:
      redis:
        condition: service_healthy
      postgres:
        condition: service_healthy

  worker:
    build: .
    command: ["runout", "worker"]
    environment: *runout-env
    volumes:
      - artifacts:/artifacts
    depends_on:
      redis:
        condition: service_healthy
      postgres:
        condition: service_healthy
    stop_grace_period: 60s

volumes:
  redis-data:
  postgres-data:
  artifacts:
  api-data:
