# The service on one host: Redis (broker and result backend), the API, workers, and optionally PostgreSQL.
#
#   TUBES_API_KEYS=change-me docker compose up --build
#   TUBES_API_KEYS=change-me DATABASE_URL=postgresql+psycopg://tubes:tubes@postgres:5432/tubes \
#       docker compose --profile postgres up --build
#   docker compose up --scale worker=3        # more workers finish a tube sooner
#
# Without PostgreSQL the job store is a SQLite file on the shared `tubes-data` volume (fine on one
# host); workers on other machines need DATABASE_URL pointing at a PostgreSQL they can all reach.
#
# Valid for Compose v2 (`docker compose`) and for Debian's docker-compose 1.29 alike, so it names
# no project (the directory does) and depends on nothing under a profile: the API waits for the
# database itself at start-up (JobStore.create_schema), and no job reaches a worker before that.

x-tubes-environment: &tubes-environment
  REDIS_URL: redis://redis:6379/0
  DATABASE_URL: ${DATABASE_URL:-sqlite:////data/tubes.sqlite}
  TUBES_DATA_DIR: /data
  TUBES_API_KEYS: ${TUBES_API_KEYS:-}
  # A keys file (team:key[:admin] per line) re-read on change, e.g. mounted at /data/keys.
  TUBES_API_KEYS_FILE: ${TUBES_API_KEYS_FILE:-}
  TUBES_MAX_BUDGET: ${TUBES_MAX_BUDGET:-2000000}
  TUBES_CORS_ORIGINS: ${TUBES_CORS_ORIGINS:-}
  # Webhooks (README): the API checks a job's callback against these, the workers sign and send.
  TUBES_WEBHOOK_ALLOWED_HOSTS: ${TUBES_WEBHOOK_ALLOWED_HOSTS:-}
  TUBES_WEBHOOK_ALLOWED_NETWORKS: ${TUBES_WEBHOOK_ALLOWED_NETWORKS:-}
  TUBES_WEBHOOK_SECRETS: ${TUBES_WEBHOOK_SECRETS:-}
  TUBES_QUEUE: tubes

services:
  redis:
    image: redis:7-alpine
    # Append-only file: queued messages survive a Redis restart.
    command: ["redis-server", "--appendonly", "yes"]
    volumes:
      - redis-data:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  api:
    build: .
    image: reachable-tubes:latest
    command: ["tubes", "serve", "--host", "0.0.0.0", "--port", "8000"]
    environment: *tubes-environment
    ports:
      - "${TUBES_PORT:-8000}:8000"
    volumes:
      - tubes-data:/data
    depends_on:
      redis:
        condition: service_healthy
    healthcheck:
      test:
        - CMD
        - python
        - -c
        - "import sys, urllib.request; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/api/v1/health', timeout=4).status != 200)"
      interval: 15s
      timeout: 5s
      start_period: 30s
      retries: 3
    restart: unless-stopped

  worker:
    image: reachable-tubes:latest
    build: .
    command:
      - celery
      - -A
      - worker.celery_app
      - worker
      - --loglevel=INFO
      - --concurrency=${TUBES_WORKER_CONCURRENCY:-2}
      - --queues=tubes
      - --without-gossip
      - --without-mingle
    environment: *tubes-environment
    volumes:
      - tubes-data:/data
    depends_on:
      redis:
        condition: service_healthy
    healthcheck:
      test: ["CMD-SHELL", "celery -A worker.celery_app inspect ping --destination celery@$$HOSTNAME --timeout 10"]
      interval: 30s
      timeout: 20s
      start_period: 30s
      retries: 3
    # Warm shutdown: a running task finishes, or its job is re-queued by the sweeper.
    stop_grace_period: 60s
    restart: unless-stopped

  postgres:
    image: postgres:16-alpine
    profiles: ["postgres"]
    environment:
      POSTGRES_USER: tubes
      POSTGRES_PASSWORD: tubes
      POSTGRES_DB: tubes
    volumes:
      - pg-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U tubes -d tubes"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

volumes:
  tubes-data:
  redis-data:
  pg-data:
