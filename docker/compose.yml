# COACH_ADMIN_TOKEN=<a secret> docker compose -f docker/compose.yml up --build
# PostgreSQL holds the rows, Redis carries the jobs, and SeaweedFS (an S3-compatible object
# store) the uploads, results and videos: the API and the workers share no folder, so either can
# run on other machines (scale with `--scale worker=N`). Each keeps a working copy in its own
# volume.
x-coach-env: &coach-env
  COACH_DATABASE_URL: postgresql+psycopg://coach:coach@postgres:5432/coach
  COACH_WORKER: celery
  COACH_BROKER_URL: redis://redis:6379/0
  COACH_STORAGE_DIR: /data/storage
  COACH_STORAGE_BACKEND: s3
  COACH_S3_ENDPOINT_URL: http://seaweedfs:8333
  COACH_S3_BUCKET: virtual-coach
  # The keys of docker/seaweedfs.json: change both for anything but a trial on one machine.
  COACH_S3_ACCESS_KEY_ID: virtual-coach
  COACH_S3_SECRET_ACCESS_KEY: virtual-coach-secret
  # Registering a coach needs this as X-Admin-Token: give your own, 12 characters or more.
  COACH_ADMIN_TOKEN: ${COACH_ADMIN_TOKEN:?set COACH_ADMIN_TOKEN to a secret of 12 characters or more}

services:
  api:
    build: {context: .., dockerfile: docker/Dockerfile}
    environment: *coach-env
    ports: ["8000:8000"]
    volumes: [api-cache:/data]
    depends_on:
      postgres: {condition: service_healthy}
      redis: {condition: service_started}
      seaweedfs: {condition: service_started}

  worker:
    build: {context: .., dockerfile: docker/Dockerfile}
    command: ["celery", "-A", "service.worker", "worker", "--concurrency=2", "--loglevel=INFO"]
    environment: *coach-env
    # Containers share the cores by weight, whatever their processes' niceness: the analyses
    # yield to the API's requests where both run on one machine (the default weight is 1024).
    cpu_shares: 128
    volumes: [worker-cache:/data]
    depends_on:
      postgres: {condition: service_healthy}
      redis: {condition: service_started}
      seaweedfs: {condition: service_started}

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

  seaweedfs:
    image: chrislusf/seaweedfs
    command: ["server", "-dir=/data", "-s3", "-s3.port=8333", "-s3.config=/etc/seaweedfs/s3.json"]
    volumes:
      - objects:/data
      - ./seaweedfs.json:/etc/seaweedfs/s3.json:ro

volumes:
  api-cache:
  worker-cache:
  objects:
  pgdata:
