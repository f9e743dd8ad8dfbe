# COACH_ADMIN_TOKEN=<a secret> docker compose -f docker/compose.yml up --build
# API and workers share the storage volume; PostgreSQL holds the rows, Redis carries the jobs.
x-coach-env: &coach-env
  COACH_DATABASE_URL: postgresql+psycopg://coach:coach@postgres:5432/coach
  COACH_WORKER: celery
  COACH_BROKER_URL: redis://redis:6379/0
  COACH_STORAGE_DIR: /data/storage
  # Registering a coach needs this as X-Admin-Token: give your own, 12 characters or more.
  COACH_ADMIN_TOKEN: ${COACH_ADMIN_TOKEN:?set COACH_ADMIN_TOKEN to a secret of 12 characters or more}

services:
  api:
    build: {context: .., dockerfile: docker/Dockerfile}
    environment: *coach-env
    ports: ["8000:8000"]
    volumes: [storage:/data]
    depends_on:
      postgres: {condition: service_healthy}
      redis: {condition: service_started}

  worker:
    build: {context: .., dockerfile: docker/Dockerfile}
    command: ["celery", "-A", "service.worker", "worker", "--concurrency=2", "--loglevel=INFO"]
    environment: *coach-env
    volumes: [storage:/data]
    depends_on:
      postgres: {condition: service_healthy}
      redis: {condition: service_started}

  postgres:
    image: postgres:16
    environment: {POSTGRES_USER: coach, POSTGRES_PASSWORD: coach, POSTGRES_DB: coach}
    volumes: [pgdata:/var/lib/postgresql/data]
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U coach"]
      interval: 2s
      retries: 30

  redis:
    image: redis:7

volumes:
  storage:
  pgdata:
