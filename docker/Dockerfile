# One image for both roles: the API (default command) and the Celery worker.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1
WORKDIR /app

COPY pyproject.toml README.md alembic.ini ./
COPY coach_core ./coach_core
COPY service ./service
COPY migrations ./migrations
RUN pip install '.[s3]'

RUN useradd --create-home coach && mkdir -p /data && chown coach /data
USER coach
ENV COACH_STORAGE_DIR=/data/storage
EXPOSE 8000
CMD ["python", "-m", "service", "--host", "0.0.0.0", "--port", "8000"]
